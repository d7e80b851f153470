"""Actuation: a generalised force ``Q`` to the inputs applied, ``u = B(q)^-1 Q``, rotor
thrusts by allocation and, optionally, saturation at the actuator limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.config import ModelConfig

__all__ = ["Actuated", "Actuation"]


@dataclass(frozen=True)
class Actuated:
    """Inputs after allocation (and saturation); a leading axis B for a batch.

    Attributes
    ----------
    u : ndarray, shape (6,)
        ``[T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]`` as applied, N and N m.
    thrusts : ndarray, shape (4,)
        Rotor thrusts, N.
    saturated : bool or ndarray of bool, shape (B,)
        Any rotor or joint at its limit.
    """

    u: np.ndarray
    thrusts: np.ndarray
    saturated: np.ndarray


class Actuation:
    """``Q -> u = B(q)^-1 Q -> rotor thrusts -> saturation -> u applied``."""

    def __init__(self, model, saturation: bool = True):
        from . import as_airframe

        self.model = model
        self.airframe = as_airframe(model)
        self.saturation = saturation

    def batch(self, q: np.ndarray, Q: np.ndarray) -> Actuated:
        """q, Q of shape (B, n) -> u (B, n), thrusts (B, r), saturated (B,)."""
        af = self.airframe
        u = af.inputs_from_force(q, Q)
        if not self.saturation:
            return Actuated(u=u, thrusts=af.thrusts_unsaturated(u), saturated=np.zeros(len(q), bool))
        thrusts, applied, flags = af.allocate(u)
        return Actuated(u=applied, thrusts=thrusts, saturated=flags.any(axis=1))

    def __call__(self, q: np.ndarray, Q: np.ndarray) -> Actuated:
        a = self.batch(np.asarray(q, float)[None], np.asarray(Q, float)[None])
        return Actuated(u=a.u[0], thrusts=a.thrusts[0], saturated=bool(a.saturated[0]))
