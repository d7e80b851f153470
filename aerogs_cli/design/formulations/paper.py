"""``paper`` (paper eqs. 13-14 literally): ``x = q``.

``Delta_m = s M^-1 M_hat - I`` (not symmetric: its 2-norm mixes the coordinates' inertia
scales), ``Delta_a = M^-1 (N_hat - N)`` (independent of the nominal scale);
``Kp' = M_hat Kp``, ``Kd' = M_hat Kd`` (paper eq. 16), ``tau = M_hat v`` so ``W = M_hat^2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Formulation, MemberPieces, register

__all__ = ["Paper", "PAPER"]


@dataclass(frozen=True)
class Paper(Formulation):
    """The paper's formulation (see the module docstring)."""

    def delta_m_norm(self, pieces: MemberPieces, scale: np.ndarray) -> np.ndarray:
        P = scale[:, None, None] * pieces.Minv_M_hat - np.eye(pieces.Minv_M_hat.shape[-1])
        return np.linalg.norm(P, ord=2, axis=(1, 2))

    def additive_map(self, Minv, R):
        return Minv

    def additive_error(self, Minv_r, R):
        return Minv_r

    def additive_scale(self, scale):
        return np.ones_like(np.asarray(scale, float))

    def q_gains(self, M_hat, Kp, Kd):
        return M_hat * Kp[:, None, :], M_hat * Kd[:, None, :]

    def blended_loop(self, M_b, Kp_q, Kd_q, Minv):
        Mbinv = np.linalg.inv(M_b)
        return Mbinv @ Kp_q, Mbinv @ Kd_q, Minv @ M_b - np.eye(Minv.shape[-1]), Minv

    def effort_weight(self, M_hat):
        return M_hat @ M_hat


PAPER = Paper(
    name="paper",
    coordinates="x = q",
    a_units="m/s^2 | rad/s^2",
    dm_text="||M^-1 M_hat - I||_2",
    da_text="||M^-1 (N_hat - N)||_2",
)

register(PAPER)
