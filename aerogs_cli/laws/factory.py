"""Controllers built from a design's artifacts: the builders behind the registry.

The names and what they build are in :mod:`aerogs_cli.laws.registry`
(``scheduled``, ``hard-switch``, ``global``, ``computed-torque``, ``scheduled-c``);
this module holds the builders' shared pieces and :func:`build_controller`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.config import Config
from ..design.formulations import bias_model
from ..design.tuning import GLOBAL_SEED_OFFSET, nominal_inertia  # noqa: F401 (GLOBAL_SEED_OFFSET: re-export)
from .base import ComputedTorque, ScheduledController
from ..design.constants import ControllerDesign
from ..design.scheduler import ScheduleLookup

__all__ = ["BuiltController", "cluster_design", "global_design", "build_controller", "build_from_design",
           "computed_torque", "scheduled_law", "global_law"]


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
    ``bounds.h5``, the formulation from ``gains.h5`` (as :class:`aerogs_cli.design.folder.Design`).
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


def global_design(cfg: Config, bounds, gains) -> tuple[ControllerDesign, float]:
    """One model for the whole envelope (``bounds.h5`` ``global/*``, calibrated like a
    cluster) with the gains tuned for it in the tune stage (``gains.h5`` ``global/*``);
    returns (design, beta)."""
    M_hat = nominal_inertia(bounds["global/M_hat"], bounds["global/nominal_scale"])
    design = ControllerDesign.from_gains(
        M_hat, bounds["global/N_hat"], gains["global/Kp"], gains["global/Kd"],
        formulation=str(gains.attrs["formulation"]), gravity_online=bias_model(str(bounds.attrs["bias"])).gravity_online,
    )  # fmt: skip
    return design, float(gains["global/beta"][0])


def build_controller(name: str, cfg: Config, samples=None, clusters=None, bounds=None, gains=None) -> BuiltController:
    """Build a controller by name from a design's artifacts (all four, or none for computed torque).

    The law's constants (bias model, formulation, filter constant, nominal models) come
    from the artifacts through :class:`aerogs_cli.design.folder.Design`; ``cfg`` gives only
    what is chosen at flight time (``[scheduler]``, ``simulate.computed_torque_wn``).

    Raises
    ------
    InputError
        An unknown name, or a design-made controller without the artifacts.
    """
    from .registry import build

    if samples is None:
        return build(name, None, cfg)
    from ..design.folder import design_of

    return build_from_design(name, design_of(samples, clusters, bounds, gains), cfg)


def build_from_design(name: str, design, cfg: Config | None = None) -> BuiltController:
    """Build the registered controller ``name`` from a :class:`aerogs_cli.design.folder.Design`.

    Parameters
    ----------
    name : str
        A key of :data:`aerogs_cli.laws.registry.CONTROLLERS`.
    design : Design
        Gives the law's constants: nominal models, gains, bias model (``bounds.h5``),
        formulation and filter constant ``T`` (``gains.h5``), model constants.
    cfg : Config, optional
        Flight-time choices: ``[scheduler]`` and ``simulate.computed_torque_wn``
        (default: the config recorded with the design).
    """
    from .registry import build

    return build(name, design, design.config if cfg is None else cfg)


def computed_torque(cfg: Config, T: float | None = None) -> BuiltController:
    """Computed torque with the exact model of ``cfg.model`` and ``simulate.computed_torque_wn``."""
    wn = cfg.simulate.computed_torque_wn
    return BuiltController("computed-torque", ComputedTorque(cfg.model, wn), 0,
                           f"exact M, N online; uniform gains wn = {wn:g} rad/s", T)  # fmt: skip


def scheduled_law(design, cfg: Config, *, k: int, name: str = "scheduled") -> BuiltController:
    """The design's scheduled law blending the ``k`` nearest clusters (``cfg.scheduler``'s lookup)."""
    sc = cfg.scheduler
    lookup = design.lookup(k, scheduler=sc)
    # the C lookup's tables are built from them
    lookup.training_ = (design.artifacts["sample"]["schedule"], design.artifacts["cluster"]["labels"])
    note = f"{k} nearest clusters ({sc.lookup} lookup)" if k > 1 else f"nearest cluster only ({sc.lookup} lookup)"
    return BuiltController(name, ScheduledController(design.model, design.law, lookup), k, note, design.T)


def global_law(design, cfg: Config) -> BuiltController:
    """One model for the whole envelope, with the gains the tune stage tuned for it."""
    s = design.artifacts["sample"]
    low = np.asarray(s.attrs["schedule_low"], float)
    high = np.asarray(s.attrs["schedule_high"], float)
    g_design, beta = global_design(design.config, design.artifacts["bound"], design.artifacts["tune"])
    lookup = ScheduleLookup(low, high, np.full((1, 12), 0.5), cfg.scheduler.weights, lookup="centroids", k=1)
    return BuiltController("global", ScheduledController(design.model, g_design, lookup), 1,
                           f"one model (K = 1), beta = {beta:.3g}", design.T)  # fmt: skip
