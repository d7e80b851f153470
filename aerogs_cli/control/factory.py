"""Controllers built from the pipeline's artifacts (and, for ``global``, one more tuning).

``scheduled``     the k nearest clusters blended (paper).
``hard-switch``   the nearest cluster only.
``global``        one nominal model for the whole space (K = 1), its bounds, and gains
                  tuned by the same GA under the same constraint.
``computed-torque`` exact M and N online with uniform gains (no artifacts needed).
``scheduled-c``   the scheduled design's exported C step (software in the loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..errors import InputError
from ..tuning import effort_weight, make_problem, nominal_inertia, tune
from .controllers import ComputedTorque, ScheduledController
from .design import ControllerDesign
from .scheduler import ScheduleLookup

__all__ = ["CONTROLLERS", "BuiltController", "cluster_design", "global_design", "build_controller", "build_from_design",
           "computed_torque"]

CONTROLLERS = ("scheduled", "hard-switch", "global", "computed-torque", "scheduled-c")

#: Seed offset of the global model's tuning, apart from every cluster's ``seed + k``.
GLOBAL_SEED_OFFSET = 1_000_003


@dataclass(frozen=True)
class BuiltController:
    """A control law built by name.

    Attributes
    ----------
    name : str
    controller : object
        The law (``batch(q, qd, q_des, qd_des, qdd_des, payload) -> Command``).
    k : int
        Clusters blended per step (0 for computed torque).
    note : str
        One line for the summary.
    T : float or None
        Derivative filter time constant the law was designed with, s (``gains.h5``);
        None for a law built without a design.
    """

    name: str
    controller: object
    k: int
    note: str
    T: float | None = None


def cluster_design(cfg: Config, clusters, bounds, gains) -> ControllerDesign:
    """The scheduled design: every cluster's nominal model and tuned gains.

    Everything comes from the artifacts (``cfg`` is not read): the bias model from
    ``bounds.h5``, the formulation from ``gains.h5`` (as :class:`aerogs_cli.design.Design`).
    """
    M_hat = nominal_inertia(clusters["M_hat"], bounds["nominal_scale"])
    gravity_online = str(bounds.attrs["bias"]) == "gravity"
    return ControllerDesign.from_gains(
        M_hat,
        clusters["N_hat_velocity"] if gravity_online else clusters["N_hat"],
        gains["Kp"],
        gains["Kd"],
        formulation=str(gains.attrs["formulation"]),
        gravity_online=gravity_online,
    )


def global_design(cfg: Config, bounds) -> tuple[ControllerDesign, float]:
    """One model for the whole envelope (``bounds.h5`` ``global/*``, calibrated like a
    cluster), tuned like a cluster; returns (design, beta)."""
    b = cfg.bound
    gm, ga = bounds["global/gamma_m"], bounds["global/gamma_a"]
    N_mean = bounds["global/N_hat"]
    M_hat = nominal_inertia(bounds["global/M_hat"], bounds["global/nominal_scale"])
    W = effort_weight(M_hat, b.formulation)
    t = cfg.tune.model_copy(update={"seed": cfg.tune.seed + GLOBAL_SEED_OFFSET, "n_jobs": 1})
    res = tune(t, make_problem(t, gm, ga, W))
    design = ControllerDesign.from_gains(
        M_hat, N_mean, res.Kp, res.Kd, formulation=b.formulation, gravity_online=b.bias == "gravity"
    )
    return design, float(1.0 / res.final.mu[0])


def build_controller(name: str, cfg: Config, samples=None, clusters=None, bounds=None, gains=None) -> BuiltController:
    """Build a controller by name from a design's artifacts (all four, or none for computed torque).

    The law's constants (bias model, formulation, filter constant, nominal models) come
    from the artifacts through :class:`aerogs_cli.design.Design`; ``cfg`` gives only
    what is chosen at flight time (``[scheduler]``, ``simulate.computed_torque_wn``).
    """
    if name == "computed-torque" and samples is None:
        return computed_torque(cfg)
    from ..design import design_of

    return build_from_design(name, design_of(samples, clusters, bounds, gains), cfg)


def computed_torque(cfg: Config, T: float | None = None) -> BuiltController:
    """Computed torque with the exact model of ``cfg.model`` and ``simulate.computed_torque_wn``."""
    wn = cfg.simulate.computed_torque_wn
    return BuiltController("computed-torque", ComputedTorque(cfg.model, wn), 0,
                           f"exact M, N online; uniform gains wn = {wn:g} rad/s", T)  # fmt: skip


def build_from_design(name: str, design, cfg: Config | None = None) -> BuiltController:
    """Build a controller by name from a :class:`aerogs_cli.design.Design`.

    Parameters
    ----------
    name : str
    design : Design
        Gives the law's constants: nominal models, gains, bias model (``bounds.h5``),
        formulation and filter constant ``T`` (``gains.h5``), model constants.
    cfg : Config, optional
        Flight-time choices: ``[scheduler]`` and ``simulate.computed_torque_wn``
        (default: the config recorded with the design).
    """
    cfg = design.config if cfg is None else cfg
    sc = cfg.scheduler
    if name == "computed-torque":
        return computed_torque(cfg, design.T)
    s = design.artifacts["sample"]
    if name == "global":
        low = np.asarray(s.attrs["schedule_low"], float)
        high = np.asarray(s.attrs["schedule_high"], float)
        g_design, beta = global_design(design.config, design.artifacts["bound"])
        lookup = ScheduleLookup(low, high, np.full((1, 12), 0.5), sc.weights, lookup="centroids", k=1)
        return BuiltController(name, ScheduledController(design.model, g_design, lookup), 1,
                               f"one model (K = 1), beta = {beta:.3g}", design.T)  # fmt: skip
    if name not in ("scheduled", "hard-switch", "scheduled-c"):
        raise InputError(f"unknown controller {name!r} (one of {', '.join(CONTROLLERS)})")
    k = sc.k_neighbors if name in ("scheduled", "scheduled-c") else 1
    lookup = design.lookup(k, scheduler=sc)
    lookup.training_ = (s["schedule"], design.artifacts["cluster"]["labels"])  # the C lookup's tables are built from them
    note = f"{k} nearest clusters ({sc.lookup} lookup)" if k > 1 else f"nearest cluster only ({sc.lookup} lookup)"
    law = ScheduledController(design.model, design.law, lookup)
    if name == "scheduled-c":
        from ..compiled.sil import SoftwareInTheLoop

        return BuiltController(name, SoftwareInTheLoop(law), k, note + ", exported C step", design.T)
    return BuiltController(name, law, k, note, design.T)
