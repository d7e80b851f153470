"""Actuation: a generalised force ``Q`` to the inputs applied, ``u = B(q)^-1 Q``, rotor
thrusts by allocation and, optionally, saturation at the actuator limits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.config import ModelConfig
from .allocation import allocate, allocation_matrix_inverse
from .dynamics import inputs_from_force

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

    def __init__(self, model: ModelConfig, saturation: bool = True):
        self.model = model
        self.saturation = saturation
        self.A_inv = allocation_matrix_inverse(model)

    def batch(self, q: np.ndarray, Q: np.ndarray) -> Actuated:
        """q, Q of shape (B, 6) -> u (B, 6), thrusts (B, 4), saturated (B,)."""
        u = inputs_from_force(q, Q)
        if not self.saturation:
            return Actuated(u=u, thrusts=np.einsum("ij,bj->bi", self.A_inv, u[:, :4]), saturated=np.zeros(len(q), bool))
        thrusts, applied, flags = allocate(self.model, u)
        return Actuated(u=applied, thrusts=thrusts, saturated=flags.any(axis=1))

    def __call__(self, q: np.ndarray, Q: np.ndarray) -> Actuated:
        a = self.batch(np.asarray(q, float)[None], np.asarray(Q, float)[None])
        return Actuated(u=a.u[0], thrusts=a.thrusts[0], saturated=bool(a.saturated[0]))
