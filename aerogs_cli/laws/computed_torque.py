"""Computed torque with the exact model (``computed-torque``): needs no design."""

from __future__ import annotations

from .factory import computed_torque
from .registry import ENGINE_NAMES, register_controller


@register_controller("computed-torque", "exact M and N online, uniform gains", needs_design=False, switching=False,
                     engines=ENGINE_NAMES, c_tables=True)
def _computed_torque(design, cfg):
    return computed_torque(cfg, None if design is None else design.T)
