"""One model for the whole envelope (``global``): K = 1, tuned like a cluster."""

from __future__ import annotations

from .factory import global_law
from .registry import ENGINE_NAMES, register_controller


@register_controller("global", "one model (K = 1) for the whole envelope, tuned like a cluster", switching=False,
                     engines=ENGINE_NAMES, c_tables=True)
def _global(design, cfg):
    return global_law(design, cfg)
