"""Controllers built from a design's artifacts: the builders behind the registry.

The names and what they build are registered by the modules of :mod:`aerogs_cli.laws`
(``scheduled``, ``hard-switch``, ``global``, ``computed-torque``) and by
:mod:`aerogs_cli.flight.sil` (``scheduled-c``); this module holds the builders' shared
pieces.  A controller is built by :meth:`aerogs_cli.design.folder.Design.controller`,
the one builder (over the registry).
"""

from __future__ import annotations

import numpy as np

from ..airframe import airframe
from ..core.config import Config
from ..design.formulations import bias_model
from ..design.tuning import nominal_inertia
from .base import ComputedTorque, ScheduledController
from .registry import BuiltController
from ..design.constants import ControllerDesign
from ..design.scheduler import ScheduleLookup

__all__ = ["global_design", "computed_torque", "scheduled_law", "global_law"]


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


def computed_torque(cfg: Config, T: float | None = None) -> BuiltController:
    """Computed torque with the exact model of ``cfg.model`` and ``simulate.computed_torque_wn``."""
    wn = cfg.simulate.computed_torque_wn
    return BuiltController("computed-torque", ComputedTorque(airframe(cfg), wn), 0,
                           f"exact M, N online; uniform gains wn = {wn:g} rad/s", T)  # fmt: skip


def scheduled_law(design, cfg: Config, *, k: int, name: str = "scheduled") -> BuiltController:
    """The design's scheduled law blending the ``k`` nearest clusters (``cfg.scheduler``'s lookup)."""
    sc = cfg.scheduler
    lookup = design.lookup(k, scheduler=sc)  # with the training data (its C tables are built from them)
    note = f"{k} nearest clusters ({sc.lookup} lookup)" if k > 1 else f"nearest cluster only ({sc.lookup} lookup)"
    return BuiltController(name, ScheduledController(design.airframe, design.law, lookup), k, note, design.T)


def global_law(design, cfg: Config) -> BuiltController:
    """One model for the whole envelope, with the gains the tune stage tuned for it."""
    s = design.artifacts["sample"]
    low = np.asarray(s.attrs["schedule_low"], float)
    high = np.asarray(s.attrs["schedule_high"], float)
    g_design, beta = global_design(design.config, design.artifacts["bound"], design.artifacts["tune"])
    sc = cfg.scheduler
    lookup = ScheduleLookup(low, high, np.full((1, 12), 0.5), sc.weights, lookup="centroids", k=1, eps=sc.eps,
                            n_candidates=sc.n_candidates)
    return BuiltController("global", ScheduledController(design.airframe, g_design, lookup), 1,
                           f"one model (K = 1), beta = {beta:.3g}", design.T)  # fmt: skip
