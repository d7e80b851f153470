"""The velocity part of the bias forces over a box of velocities, by construction.

``M`` depends on the attitude, the joint angles and the payload only; the velocity part
of the bias forces, ``N_v = N - G = C(q, q_dot) q_dot``, is a quadratic form in
``q_dot`` at a fixed configuration:

    N_v(q_dot) = sum_ij q_dot_i q_dot_j c_ij,      c_ij = c_ji in R^n.

So one configuration stands for every velocity of the envelope's box
``|q_dot_i| <= r_i``, and the additive model error of a cluster with nominal bias
``n_hat``,

    Delta_a(q_dot) = A (n_hat - n_b - N_v(q_dot))     (A = M^-1, or R M^-1 normalised),

has over the whole box the bound (triangle inequality about the box's centre
``n_mid = sum_i (r_i^2 / 2) c_ii``; ``q_dot_i^2 - r_i^2/2`` and ``q_dot_i q_dot_j`` range
over ``[-r_i^2/2, r_i^2/2]`` and ``[-r_i r_j, r_i r_j]``)

    sup ||Delta_a|| <= ||A (n_hat - n_b - n_mid)|| + sum_i (r_i^2/2) ||A c_ii||
                       + sum_{i<j} 2 r_i r_j ||A c_ij||.

The coefficients come from the exact model by polarisation (``N_v`` at ``e_i`` and
``e_i + e_j``), so they are exact to rounding.  Measured on the paper model with the
default envelope, the bound is 1.3 to 1.8 times the brute-force maximum over a 5^6 grid
of the box (joint rates dominate; with body rates zero it is within 7 %).
"""

from __future__ import annotations

import numpy as np

from ..core.config import ModelConfig
from ..airframe import as_airframe

__all__ = ["velocity_coefficients", "box_centre", "box_bound", "quadratic_velocity_bias"]


def velocity_coefficients(model: ModelConfig, q: np.ndarray, payload: np.ndarray) -> np.ndarray:
    """Coefficients of ``N_v`` as a quadratic form in ``q_dot``.

    Parameters
    ----------
    q : ndarray, shape (k, n)
    payload : ndarray, shape (k, 4)

    Returns
    -------
    ndarray, shape (k, n, n, n)
        ``c[k, i, j]`` (N or N m per (unit rate)^2), symmetric in ``i, j``, such that
        ``N_v = sum_ij q_dot_i q_dot_j c[k, i, j]``.
    """
    af = as_airframe(model)
    q = np.asarray(q, float)
    payload = np.asarray(payload, float)
    n, d = len(q), af.n
    G = af.gravity(q, payload)
    E = np.eye(d)
    diag = np.stack([af.bias_forces(q, np.broadcast_to(E[i], (n, d)), payload) - G for i in range(d)], axis=1)
    c = np.zeros((n, d, d, d))
    for i in range(d):
        c[:, i, i] = diag[:, i]
        for j in range(i + 1, d):
            both = af.bias_forces(q, np.broadcast_to(E[i] + E[j], (n, d)), payload) - G
            c[:, i, j] = c[:, j, i] = 0.5 * (both - diag[:, i] - diag[:, j])
    return c


def quadratic_velocity_bias(c: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """``N_v`` from the coefficients: c (k, n, n, n), qd (k, n) -> (k, n)."""
    return np.einsum("ni,nj,nijk->nk", qd, qd, c)


def box_centre(c: np.ndarray, rates) -> np.ndarray:
    """Centre of the range of ``N_v`` over the box: ``sum_i (r_i^2 / 2) c_ii``, (k, n)."""
    r = np.asarray(rates, float)
    d = np.arange(c.shape[1])
    return np.einsum("i,nik->nk", r**2 / 2.0, c[:, d, d])


def box_bound(A: np.ndarray, residual: np.ndarray, c: np.ndarray, rates) -> np.ndarray:
    """Bound on ``sup over the box ||A (residual + n_mid - N_v(q_dot))||`` (module docstring).

    Parameters
    ----------
    A : ndarray, shape (k, n, n)
        Error map (``M^-1``, or ``R M^-1`` for the normalised formulation).
    residual : ndarray, shape (k, n)
        The constant part of the error at the box centre, ``n_hat - n_b - n_mid``.
    c : ndarray, shape (k, n, n, n)
        :func:`velocity_coefficients`.
    rates : sequence of n floats
        Half-widths of the velocity box.

    Returns
    -------
    ndarray, shape (k,)
    """
    r = np.asarray(rates, float)
    d = np.arange(c.shape[1])
    iu = np.triu_indices(c.shape[1], 1)
    Ac = np.linalg.norm(np.einsum("nab,nijb->nija", A, c), axis=-1)  # (k, n, n)
    diag = (r**2 / 2.0 * Ac[:, d, d]).sum(axis=1)
    cross = (2.0 * np.outer(r, r)[iu] * Ac[:, iu[0], iu[1]]).sum(axis=1)
    return np.linalg.norm(np.einsum("nab,nb->na", A, residual), axis=1) + diag + cross
