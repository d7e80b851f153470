"""The scheduled law of the paper (``scheduled``) and its nearest-cluster variant (``hard-switch``)."""

from __future__ import annotations

from .factory import scheduled_law
from .registry import ENGINE_NAMES, register_controller


@register_controller("scheduled", "the k nearest clusters blended (paper)", engines=ENGINE_NAMES, c_tables=True)
def _scheduled(design, cfg):
    return scheduled_law(design, cfg, k=cfg.scheduler.k_neighbors)


@register_controller("hard-switch", "the nearest cluster only", engines=ENGINE_NAMES, c_tables=True)
def _hard_switch(design, cfg):
    return scheduled_law(design, cfg, k=1, name="hard-switch")
