"""What ``aerogs airframe`` prints: a plain summary of an airframe (data, no printing)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Airframe

__all__ = ["AirframeReport", "describe"]


@dataclass(frozen=True)
class AirframeReport:
    """Summary of an airframe at rest, level, joints at zero, no payload.

    Attributes
    ----------
    kind : str
    n : int
    mass : float
        Total mass, kg.
    com : ndarray, shape (3,)
        Centre of mass in the base frame, m.
    dofs : list of (name, unit, low, high, torque_max)
        ``torque_max`` is None for the base coordinates (driven by the rotors).
    rotors : list of (name, x, y, z, spin, k, thrust_min, thrust_max, hover, margin)
    rank : int
        Rank of the allocation matrix.
    hover_feasible : bool
    """

    kind: str
    n: int
    mass: float
    com: np.ndarray
    dofs: list
    rotors: list
    rank: int
    hover_feasible: bool


def describe(af: Airframe) -> AirframeReport:
    """The :class:`AirframeReport` of an airframe."""
    hover = af.hover()
    dofs = [(af.names[0], af.units[0], -np.inf, np.inf, None)]
    dofs += [(af.names[i], af.units[i], -np.inf, np.inf, None) for i in (1, 2, 3)]
    for j in range(af.n_joints):
        dofs.append((af.names[4 + j], af.units[4 + j], float(af.joint_low[j]), float(af.joint_high[j]),
                     float(af.joint_torque_max[j])))  # fmt: skip
    t = af.rotors
    rotors = [
        (t.names[i], *map(float, t.position[i]), "ccw" if t.spin[i] > 0 else "cw", float(t.k[i]),
         float(t.thrust_min[i]), float(t.thrust_max[i]), float(hover.thrusts[i]), float(hover.margin[i]))
        for i in range(t.count)
    ]  # fmt: skip
    return AirframeReport(kind=af.kind, n=af.n, mass=af.total_mass(), com=af.centre_of_mass(np.zeros(af.n)),
                          dofs=dofs, rotors=rotors, rank=t.rank(), hover_feasible=hover.feasible)  # fmt: skip
