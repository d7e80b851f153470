"""``normalized``: ``x = R q`` with ``R = M_hat^(1/2)`` (symmetric square root).

``Delta_m = R M^-1 R - I`` (symmetric; same eigenvalues as the paper's, 2-norm
``max |s lambda(R M^-1 R) - 1|``), ``Delta_a = sqrt(s) R M^-1 (N_hat - N)``;
``Kp' = R Kp R``, ``Kd' = R Kd R`` (symmetric positive definite), ``tau = R v`` so ``W = M_hat``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Formulation, MemberPieces, register

__all__ = ["Normalized", "NORMALIZED"]


def sqrtm_spd(A: np.ndarray) -> np.ndarray:
    """Symmetric square root of a batch of SPD matrices, (..., n, n)."""
    lam, V = np.linalg.eigh(A)
    return np.einsum("...ij,...j,...kj->...ik", V, np.sqrt(lam), V)


@dataclass(frozen=True)
class Normalized(Formulation):
    """The mass-normalised formulation (see the module docstring)."""

    def delta_m_norm(self, pieces: MemberPieces, scale: np.ndarray) -> np.ndarray:
        return np.abs(scale[:, None] * pieces.eig - 1.0).max(axis=1)

    def additive_map(self, Minv, R):
        return R @ Minv

    def additive_error(self, Minv_r, R):
        return np.einsum("nij,nj->ni", R, Minv_r)

    def additive_scale(self, scale):
        return np.sqrt(scale)

    def q_gains(self, M_hat, Kp, Kd):
        R = sqrtm_spd(M_hat)
        return R @ (Kp[:, :, None] * R), R @ (Kd[:, :, None] * R)

    def blended_loop(self, M_b, Kp_q, Kd_q, Minv):
        L = sqrtm_spd(M_b)
        Linv = np.linalg.inv(L)
        return Linv @ Kp_q @ Linv, Linv @ Kd_q @ Linv, L @ Minv @ L - np.eye(Minv.shape[-1]), L @ Minv

    def effort_weight(self, M_hat):
        return M_hat

    def gain_datasets(self, M_hat, e_tol):
        bound_q = e_tol * np.sqrt(np.diagonal(np.linalg.inv(M_hat), axis1=1, axis2=2))
        return {"error_bound_q": (bound_q, "m | rad", "per-coordinate error bound e_tol sqrt((M_hat^-1)_jj)")}


NORMALIZED = Normalized(
    name="normalized",
    coordinates="x = R q, R = M_hat^(1/2)",
    a_units="sqrt(kg) m/s^2",
    dm_text="||R M^-1 R - I||_2",
    da_text="||R M^-1 (N_hat - N)||_2",
)

register(NORMALIZED)
