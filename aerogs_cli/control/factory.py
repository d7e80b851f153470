"""Controllers built from the pipeline's artifacts.

``scheduled``     the k nearest clusters blended (paper).
``hard-switch``   the nearest cluster only.
``global``        one nominal model for the whole space (K = 1), its bounds, and the gains
                  the tune stage tuned for it by the same GA under the same constraint.
``computed-torque`` exact M and N online with uniform gains (no artifacts needed).
``scheduled-c``   the scheduled design's exported C step (software in the loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..formulations import bias_model
from ..tuning import GLOBAL_SEED_OFFSET, nominal_inertia  # noqa: F401 (GLOBAL_SEED_OFFSET: re-export)
from .controllers import ComputedTorque, ScheduledController
from .design import ControllerDesign
from .scheduler import ScheduleLookup

__all__ = ["CONTROLLERS", "BuiltController", "cluster_design", "global_design", "build_controller"]

CONTROLLERS = ("scheduled", "hard-switch", "global", "computed-torque", "scheduled-c")


@dataclass(frozen=True)
class BuiltController:
    name: str
    controller: object
    k: int
    note: str


def _nominal_bias(cfg: Config, N_hat, N_hat_velocity):
    return N_hat_velocity if cfg.bound.bias == "gravity" else N_hat


def cluster_design(cfg: Config, clusters, bounds, gains) -> ControllerDesign:
    """The scheduled design: every cluster's nominal model and tuned gains."""
    M_hat = nominal_inertia(clusters["M_hat"], bounds["nominal_scale"])
    return ControllerDesign.from_gains(
        M_hat,
        _nominal_bias(cfg, clusters["N_hat"], clusters["N_hat_velocity"]),
        gains["Kp"],
        gains["Kd"],
        formulation=str(gains.attrs["formulation"]),
        gravity_online=cfg.bound.bias == "gravity",
    )


def global_design(cfg: Config, bounds, gains) -> tuple[ControllerDesign, float]:
    """One model for the whole envelope (``bounds.h5`` ``global/*``, calibrated like a
    cluster) with the gains tuned for it in the tune stage (``gains.h5`` ``global/*``);
    returns (design, beta)."""
    M_hat = nominal_inertia(bounds["global/M_hat"], bounds["global/nominal_scale"])
    design = ControllerDesign.from_gains(
        M_hat, bounds["global/N_hat"], gains["global/Kp"], gains["global/Kd"],
        formulation=str(gains.attrs["formulation"]), gravity_online=bias_model(cfg.bound.bias).gravity_online,
    )  # fmt: skip
    return design, float(gains["global/beta"][0])


def build_controller(name: str, cfg: Config, samples=None, clusters=None, bounds=None, gains=None) -> BuiltController:
    """Build a controller by name from the artifacts it needs."""
    sc = cfg.scheduler
    if name == "computed-torque":
        wn = cfg.simulate.computed_torque_wn
        return BuiltController(name, ComputedTorque(cfg.model, wn), 0, f"exact M, N online; uniform gains wn = {wn:g} rad/s")
    low = np.asarray(samples.attrs["schedule_low"], float)
    high = np.asarray(samples.attrs["schedule_high"], float)
    if name == "global":
        design, beta = global_design(cfg, bounds, gains)
        lookup = ScheduleLookup(low, high, np.full((1, 12), 0.5), sc.weights, lookup="centroids", k=1)
        return BuiltController(name, ScheduledController(cfg.model, design, lookup), 1, f"one model (K = 1), beta = {beta:.3g}")
    design = cluster_design(cfg, clusters, bounds, gains)
    k = sc.k_neighbors if name in ("scheduled", "scheduled-c") else 1
    lookup = ScheduleLookup(
        low, high, clusters["schedule_centroids"], sc.weights, lookup=sc.lookup, k=k, eps=sc.eps,
        samples_schedule=samples["schedule"], labels=clusters["labels"], n_candidates=sc.n_candidates,
    )  # fmt: skip
    lookup.training_ = (samples["schedule"], clusters["labels"])  # the C lookup's tables are built from them
    note = f"{k} nearest clusters ({sc.lookup} lookup)" if k > 1 else f"nearest cluster only ({sc.lookup} lookup)"
    law = ScheduledController(cfg.model, design, lookup)
    if name == "scheduled-c":
        from ..compiled.sil import SoftwareInTheLoop

        return BuiltController(name, SoftwareInTheLoop(law), k, note + ", exported C step")
    return BuiltController(name, law, k, note)
