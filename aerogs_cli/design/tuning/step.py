"""Exact finite-horizon step-response metrics of the nominal PD loop, in closed form.

Per axis the nominal loop is the plant ``1/s^2`` with ``v = Kp (r - x) - Kd f``, where
``f`` is the measured velocity through the filter ``1/(T s + 1)``.  For a unit step in
``r`` the error and the virtual input are strictly proper rational functions

    E(s) = (T s^2 + s + Kd) / D(s),      V(s) = Kp (T s^2 + s) / D(s),
    D(s) = T s^3 + s^2 + (Kp T + Kd) s + Kp,

so with the poles ``p_a`` of D and the residues ``r_a = num(p_a) / D'(p_a)``,
``e(t) = sum_a r_a exp(p_a t)`` and every product integral has the closed form

    int_0^H e_i(t) e_j(t) dt = sum_ab r_ia r_jb (exp((p_ia + p_jb) H) - 1) / (p_ia + p_jb).

That gives the RMSE over the horizon H and the mean control effort
``(1/H) int v^T W v dt`` (``W = M_hat`` for ``tau = R v``; ``W = M_hat^2`` for
``tau = M_hat y``) exactly, with no time stepping, vectorised over any batch of gains.
Nearly repeated poles (relative gap below 1e-3) are separated by a relative nudge of
Kd of 1e-8 to 1e-4 (see :func:`_separated_poles`), which changes the metrics by far less
than the GA can resolve.
"""

from __future__ import annotations

import numpy as np

__all__ = ["closed_loop_poles", "step_metrics"]


def _pairs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axis pairs ``i <= j`` of ``n`` axes and which of them are ``i == j``."""
    pi, pj = np.triu_indices(n)
    return pi, pj, np.flatnonzero(pi == pj)


def closed_loop_poles(Kp: np.ndarray, Kd: np.ndarray, T: float) -> np.ndarray:
    """Roots of ``T s^3 + s^2 + (Kp T + Kd) s + Kp``, shape ``Kp.shape + (3,)`` (rad/s)."""
    Kp, Kd = np.broadcast_arrays(np.asarray(Kp, float), np.asarray(Kd, float))
    comp = np.zeros(Kp.shape + (3, 3))
    comp[..., 0, 0] = -1.0 / T
    comp[..., 0, 1] = -(Kp * T + Kd) / T
    comp[..., 0, 2] = -Kp / T
    comp[..., 1, 0] = 1.0
    comp[..., 2, 1] = 1.0
    return np.linalg.eigvals(comp)


#: Poles closer than this (relative to the largest) are separated before the residue sum,
#: whose cancellation error grows like machine epsilon / gap^2.
POLE_GAP = 1e-3


def _relative_gap(p):
    gap = np.minimum.reduce([np.abs(p[..., 0] - p[..., 1]), np.abs(p[..., 0] - p[..., 2]), np.abs(p[..., 1] - p[..., 2])])
    return gap / np.abs(p).max(axis=-1)


def _separated_poles(Kp, Kd, T):
    """Poles of every axis, nudging Kd where they nearly coincide.

    A double root splits like sqrt(delta) and a triple one like delta^(1/3) under a
    relative change delta of Kd, so delta = 1e-8 ... 1e-4 (raised until the gap exceeds
    :data:`POLE_GAP`) changes the metrics by at most ~delta while keeping the residue sum
    accurate to ~1e-10.
    """
    p = closed_loop_poles(Kp, Kd, T)
    delta = 1e-8
    while delta <= 1e-4:
        close = _relative_gap(p) < POLE_GAP
        if not close.any():
            break
        Kd = np.where(close, Kd * (1.0 + delta), Kd)
        p = np.where(close[..., None], closed_loop_poles(Kp, Kd, T), p)
        delta *= 10.0
    return p, Kd


def step_metrics(
    Kp: np.ndarray, Kd: np.ndarray, T: float, horizon: float, W: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """RMSE and mean effort of the unit-step response on every axis at once.

    Parameters
    ----------
    Kp, Kd : ndarray, shape (..., n)
        Diagonal PD gains (1/s^2 and 1/s), positive.
    T : float
        Derivative filter time constant, s.
    horizon : float
        H, s.
    W : ndarray, shape (..., n, n), optional
        Effort weight (``tau^T tau = v^T W v``); identity when omitted.

    Returns
    -------
    rmse : ndarray, shape (...)
        ``sqrt(mean over axes and time of e^2)`` for a simultaneous unit step on all axes.
    effort : ndarray, shape (...)
        ``(1/H) int_0^H v^T W v dt``.
    """
    Kp = np.asarray(Kp, float)
    Kd = np.asarray(Kd, float)
    p, Kd = _separated_poles(Kp, Kd, T)  # (..., n, 3)
    _PI, _PJ, _DIAG = _pairs(p.shape[-2])  # noqa: N806
    dD = 3.0 * T * p**2 + 2.0 * p + (Kp * T + Kd)[..., None]
    r_e = (T * p**2 + p + Kd[..., None]) / dD
    r_v = Kp[..., None] * (T * p**2 + p) / dD
    H = float(horizon)
    # integrals of products of modes for the n (n + 1) / 2 axis pairs i <= j (21 for n = 6;
    # the n with i == j serve the RMSE too): phi[..., pair, a, b] = int_0^H exp((p_ia + p_jb) t) dt
    lam = p[..., _PI, :, None] + p[..., _PJ, None, :]  # (..., pairs, 3, 3)
    phi = np.expm1(lam * H) / lam
    diag = phi[..., _DIAG, :, :]
    ise = np.einsum("...ia,...ib,...iab->...i", r_e, r_e, diag).real  # (..., n)
    rmse = np.sqrt(np.maximum(ise, 0.0).mean(axis=-1) / H)
    S = np.einsum("...pa,...pb,...pab->...p", r_v[..., _PI, :], r_v[..., _PJ, :], phi).real  # (..., pairs)
    if W is None:
        effort = S[..., _DIAG].sum(axis=-1) / H
    else:
        Wp = np.asarray(W, float)[..., _PI, _PJ] * np.where(_PI == _PJ, 1.0, 2.0)
        effort = np.einsum("...p,...p->...", Wp, S) / H
    return rmse, effort
