"""Metrics of a closed-loop run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .simulator import SimulationResult

__all__ = ["RunMetrics", "run_metrics", "count_switches"]


def count_switches(active: np.ndarray) -> int:
    """Changes of the top-1 cluster between consecutive steps."""
    return int((np.diff(active) != 0).sum())


@dataclass(frozen=True)
class RunMetrics:
    """Attributes: rmse, max_error (n,) in m / rad; effort mean ||u||^2 (N^2 mixed);
    total_variation mean |du|/dt summed over inputs (N/s mixed); saturated_time s;
    compute_us mean and p99 controller time per step, us; switches, unique_clusters;
    peak_thrust N; peak_joint_torque N m."""

    rmse: np.ndarray
    max_error: np.ndarray
    effort: float
    total_variation: float
    saturated_time: float
    compute_us: float
    compute_us_p99: float
    switches: int
    unique_clusters: int
    peak_thrust: float
    peak_joint_torque: float


def run_metrics(r: SimulationResult) -> RunMetrics:
    e = r.q_des - r.q
    dt = r.t[1] - r.t[0] if len(r.t) > 1 else 1.0
    duration = len(r.t) * dt
    has_clusters = r.neighbors.shape[1] > 0 and r.weights.sum() > 0
    active = r.neighbors[:, 0] if has_clusters else np.zeros(len(r.t), dtype=int)
    return RunMetrics(
        rmse=np.sqrt((e**2).mean(axis=0)),
        max_error=np.abs(e).max(axis=0),
        effort=float((r.u**2).sum(axis=1).mean()),
        total_variation=float(np.abs(np.diff(r.u, axis=0)).sum() / duration),
        saturated_time=float(r.saturated.sum() * dt),
        compute_us=float(r.compute_time.mean() * 1e6),
        compute_us_p99=float(np.percentile(r.compute_time, 99) * 1e6),
        switches=count_switches(active) if has_clusters else 0,
        unique_clusters=int(len(np.unique(active))) if has_clusters else 0,
        peak_thrust=float(r.rotor_thrust.max()),
        peak_joint_torque=float(np.abs(r.u[:, 4:]).max()) if r.u.shape[1] > 4 else 0.0,
    )
