"""Software in the loop: the scheduled design's C step flown by the Python simulator
(controller ``scheduled-c``, registered here).

``--controller scheduled-c`` wraps the Python law in :class:`SoftwareInTheLoop`; the
simulator then asks it for its flight controller, which runs the exported C step
(velocity filter, lookup, blended law, B^-1, allocation, saturation) on the design's
tables, while the plant stays whatever the engine is (Pinocchio with ``engine =
"python"``).
"""

from __future__ import annotations

from ..laws.factory import scheduled_law
from ..laws.registry import ENGINE_NAMES, BuiltController, register_controller
from .closed_loop import c_design_for
from .law import CFlightController, CompiledLaw

__all__ = ["SoftwareInTheLoop"]


class SoftwareInTheLoop:
    """The C law of a Python ``ScheduledController``.

    Parameters
    ----------
    python_law : ScheduledController
        Built by :meth:`aerogs_cli.design.folder.Design.controller` (its lookup carries
        the training samples the C tables are made from).
    """

    def __init__(self, python_law):
        self.python_law = python_law
        self.model = python_law.model

    def flight_controller(self, *, saturation: bool, T: float, dt: float) -> CFlightController:
        """The C step with these actuation and filter settings (FlightController's interface)."""
        return CFlightController(c_design_for(self.python_law, self.model, saturation=saturation, T=T, dt=dt))

    def batch(self, q, qd, q_des, qd_des, qdd_des, payload):
        """The C law alone (no filter, no actuation): ``Command`` for (B, 6) arrays."""
        design = c_design_for(self.python_law, self.model, saturation=True, T=1.0, dt=1.0)
        return CompiledLaw(design).batch(q, qd, q_des, qd_des, qdd_des, payload)


@register_controller("scheduled-c", "the scheduled design's exported C step (software in the loop)",
                     engines=ENGINE_NAMES)
def _scheduled_c(design, cfg):
    bc = scheduled_law(design, cfg, k=cfg.scheduler.k_neighbors, name="scheduled-c")
    return BuiltController("scheduled-c", SoftwareInTheLoop(bc.controller), bc.k, bc.note + ", exported C step", bc.T)
