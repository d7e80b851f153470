"""Held-out coverage: how often fresh states exceed their cluster's percentile bound.

A percentile bound is not a worst case.  Fresh states, drawn uniformly over the sampled
ranges (between the grid's points and velocity vectors), are assigned to a cluster by a
scheduler lookup (nearest schedule centroid, or nearest training samples), as the
controller would, and their actual uncertainty against that cluster's nominal model is
compared with the cluster's bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bounds import member_uncertainty
from .control.scheduler import ScheduleLookup
from .config import ModelConfig, SampleConfig
from .model import bias_forces, gravity, mass_matrix
from .sampling import random_states

__all__ = ["Coverage", "coverage"]


@dataclass(frozen=True)
class Coverage:
    """Held-out coverage result.

    Attributes
    ----------
    schedule : ndarray, shape (n, 12)
    cluster : ndarray of int, shape (n,)
    dm, da : ndarray, shape (n,)
        Actual ``||Delta_m||`` and ``||Delta_a||`` in the driving formulation.
    exceeded_m, exceeded_a : ndarray of bool, shape (n,)
    dm_paper, dm_normalized : ndarray, shape (n,)
        The multiplicative norm in each formulation, for comparison.
    """

    schedule: np.ndarray
    cluster: np.ndarray
    dm: np.ndarray
    da: np.ndarray
    exceeded_m: np.ndarray
    exceeded_a: np.ndarray
    dm_paper: np.ndarray
    dm_normalized: np.ndarray

    @property
    def fraction_m(self) -> float:
        return float(self.exceeded_m.mean())

    @property
    def fraction_a(self) -> float:
        return float(self.exceeded_a.mean())

    @property
    def fraction_any(self) -> float:
        return float((self.exceeded_m | self.exceeded_a).mean())


def coverage(
    model: ModelConfig,
    sample_cfg: SampleConfig,
    schedule_low: np.ndarray,
    schedule_high: np.ndarray,
    lookups: dict[str, ScheduleLookup],
    M_hat: np.ndarray,
    N_hat_b: np.ndarray,
    nominal_scale: np.ndarray,
    gamma_m: np.ndarray,
    gamma_a: np.ndarray,
    *,
    formulation: str,
    bias: str,
    n: int,
    seed: int,
) -> dict[str, Coverage]:
    """Draw ``n`` fresh states and check them against their assigned cluster's bounds.

    Returns
    -------
    dict of str to Coverage
        One result per lookup of ``lookups`` (same fresh states for all).
    """
    sched, q, qd, payload = random_states(sample_cfg, schedule_low, schedule_high, n, seed)
    M = mass_matrix(model, q, payload)
    N = bias_forces(model, q, qd, payload)
    if bias == "gravity":
        N = N - gravity(model, q, payload)
    out = {}
    for name, lookup in lookups.items():
        labels = lookup.nearest(sched)
        mem = member_uncertainty(M, N, labels, M_hat, N_hat_b, nominal_scale)
        dm = getattr(mem, f"dm_{formulation}")
        da = getattr(mem, f"da_{formulation}")
        out[name] = Coverage(
            schedule=sched,
            cluster=labels,
            dm=dm,
            da=da,
            exceeded_m=dm > gamma_m[labels],
            exceeded_a=da > gamma_a[labels],
            dm_paper=mem.dm_paper,
            dm_normalized=mem.dm_normalized,
        )
    return out
