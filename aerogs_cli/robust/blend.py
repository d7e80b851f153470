"""A certificate of the blended law over *every* weight vector: passivity and a box bound.

The scheduled law blends k clusters with weights ``w`` (``w_1`` the nearest, the largest):
``Q = M_b q_dd_des + Kd_b e_dot + Kp_b e + N_b (+ G)`` with ``X_b = sum_i w_i X_i``.
Against the true plant ``M q_dd + N = Q`` the frozen error loop is

    M e_dd + Kd_b s/(1 + s T) e + Kp_b e = d,     d = (N - N_b) + (M - M_b) q_dd_des.

Stability for every weight vector (exact)
-----------------------------------------
When every cluster's q-space gains are symmetric positive definite (the ``normalized``
formulation: ``Kp' = R Kp R``), so is any convex combination.  With the filter state
``f`` (``T f_dot = e_dot - f``), ``V = e_dot' M e_dot / 2 + e' Kp_b e / 2 + T f' Kd_b f / 2``
has ``V_dot = -f' Kd_b f <= 0`` and, by LaSalle, the loop is exponentially stable for
*every* symmetric positive definite ``M`` (no bound on the model error is needed), every
cluster set and every weight vector.

Robust performance for every weight vector (a proven bound)
-----------------------------------------------------------
The certificate's premise is the top-1 cluster ``c``'s calibrated bounds:
``||R M^-1 R - I|| <= gamma_m`` and ``||R M^-1 (N_hat_c - N)|| <= gamma_a`` with
``R = M_hat_c^(1/2)``.  In ``y = R e`` the loop is ``H y_dd + K'(s) y = R^-1 d`` with
``H = R^-1 M R^-1`` (eigenvalues in ``[1/(1 + gamma_m), 1/(1 - gamma_m)]``),
``K'(s) = Kp'' + s/(1 + sT) Kd''`` and ``Kp'' = sum_i w_i R^-1 Kp_i' R^-1`` (symmetric
positive definite).  For a unit vector ``x``, ``||Z x|| >= |x* Z x|`` with
``x* Z x = p + Re(s~) k - w^2 h + j Im(s~) k`` (``p, k, h`` the Rayleigh quotients of
``Kp'', Kd'', H``; ``Re s~ >= 0``, ``Im s~ >= 0``), so

    sigma_min(Z(jw)) >= f(w) = sqrt(dist(0, [p_lo + Re s~ k_lo - w^2 h_hi,
                                            p_hi + Re s~ k_hi - w^2 h_lo])^2 + (Im s~ k_lo)^2)

over any box holding the eigenvalues.  Eigenvalue extremes are concave (``lambda_min``) and
convex (``lambda_max``) in ``w``: with at most a mass ``lam`` on the other clusters,
``p_lo >= min(a_c, (1 - lam) a_c + lam a_min)`` where ``a_j = lambda_min(R^-1 Kp_j' R^-1)``
and ``a_min`` is the smallest over *all* clusters (the bound needs no knowledge of which
clusters the lookup can blend), and so on.  The feedback part of ``R^-1 d`` is
``-H Delta_a`` plus the blended bias difference:
``||R^-1 (N - N_b)|| <= gamma_a / (1 - gamma_m) + lam max_j ||R^-1 (N_hat_j - N_hat_c)||``.
Then ``||y(jw)|| <= G / f(w)`` at every frequency; :func:`box_gain_bound` proves the
supremum over all ``w >= 0`` (interval bounds between grid points, bisected as in
:mod:`.certified`), and "ratio ``= G sup 1/f / e_tol < 1``" is the certificate: the
residual moves the top-1 cluster's mass-normalised error by less than ``e_tol``, as the
cluster's own mu certificate says of its own loop.  The feedforward difference
``(M - M_b) q_dd_des`` enters where ``Delta_m q_dd_des`` enters the cluster's loop; neither
certificate bounds it.

:func:`blend_caps` finds, per top-1 cluster, the largest mass ``lam`` the other clusters may
carry with a proven ratio below 1; the law caps the blend there (``lam = 0``: the nearest
cluster alone, certified by its own mu bound).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

__all__ = ["PairSpectra", "pair_spectra", "box_gain_bound", "BlendCaps", "blend_caps", "cap_weights", "symmetric_gains"]


@dataclass(frozen=True)
class PairSpectra:
    """What cluster j's terms look like in cluster c's coordinates ``y = R_c e`` (K, K) each.

    Attributes
    ----------
    kp_min, kp_max, kd_min, kd_max : ndarray
        Extreme eigenvalues of ``R_c^-1 Kp_j' R_c^-1`` and ``R_c^-1 Kd_j' R_c^-1`` (1/s^2, 1/s).
    nu : ndarray
        ``||R_c^-1 (N_hat_j - N_hat_c)||`` (the formulation's additive units).
    """

    kp_min: np.ndarray
    kp_max: np.ndarray
    kd_min: np.ndarray
    kd_max: np.ndarray
    nu: np.ndarray


def symmetric_gains(Kp_q: np.ndarray, Kd_q: np.ndarray, rtol: float = 1e-9) -> bool:
    """Are all q-space gains symmetric positive definite (the passivity argument's hypothesis)?"""
    for G in (np.asarray(Kp_q, float), np.asarray(Kd_q, float)):
        scale = np.abs(G).max(axis=(1, 2))
        if not np.all(np.abs(G - np.swapaxes(G, 1, 2)).max(axis=(1, 2)) <= rtol * scale):
            return False
        if not np.all(np.linalg.eigvalsh(0.5 * (G + np.swapaxes(G, 1, 2)))[:, 0] > 0):
            return False
    return True


def pair_spectra(M_hat: np.ndarray, Kp_q: np.ndarray, Kd_q: np.ndarray, N_hat: np.ndarray, *, chunk: int = 32) -> PairSpectra:
    """:class:`PairSpectra` of K clusters: scaled nominal inertia (K, 6, 6), symmetric q-space
    gains (K, 6, 6), nominal bias (K, 6)."""
    M_hat, Kp_q, Kd_q, N_hat = (np.asarray(x, float) for x in (M_hat, Kp_q, Kd_q, N_hat))
    K, n = N_hat.shape
    lam, V = np.linalg.eigh(M_hat)
    if not np.all(lam > 0):
        raise InputError("pair_spectra: a nominal inertia is not positive definite")
    Ri = np.einsum("kij,kj,klj->kil", V, 1.0 / np.sqrt(lam), V)  # R_c^-1, symmetric
    out = {k: np.empty((K, K)) for k in ("kp_min", "kp_max", "kd_min", "kd_max", "nu")}
    for s in range(0, K, chunk):
        r = Ri[s : s + chunk]
        for G, lo, hi in ((Kp_q, "kp_min", "kp_max"), (Kd_q, "kd_min", "kd_max")):
            X = np.einsum("cab,jbd,cde->cjae", r, G, r)
            ev = np.linalg.eigvalsh(0.5 * (X + np.swapaxes(X, 2, 3)))
            out[lo][s : s + chunk], out[hi][s : s + chunk] = ev[..., 0], ev[..., -1]
        dN = N_hat[None, :, :] - N_hat[s : s + chunk, None, :]
        out["nu"][s : s + chunk] = np.linalg.norm(np.einsum("cab,cjb->cja", r, dN), axis=2)
    return PairSpectra(**out)


def _re_im(w, T):
    """``Re s~``, ``Im s~`` of ``s~ = jw / (1 + jwT)`` (w may be inf)."""
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        d = 1.0 + (w * T) ** 2
        re = np.where(np.isinf(w), (1.0 / T) if T > 0 else 0.0, w * w * T / d)
        im = np.where(np.isinf(w), 0.0 if T > 0 else np.inf, w / d)
    return re, im


def _f_lower(lo, hi, p_lo, p_hi, k_lo, k_hi, h_lo, h_hi, T):
    """Lower bound of ``f(w)`` (module docstring) over ``w`` in ``[lo, hi]``."""
    r0, i0 = _re_im(lo, T)
    r1, i1 = _re_im(hi, T)
    with np.errstate(invalid="ignore", over="ignore"):
        re_lo = p_lo + r0 * k_lo - hi * hi * h_hi  # Re s~ increasing, w^2 h largest at hi
        re_hi = p_hi + r1 * k_hi - lo * lo * h_lo
        dist = np.where((re_lo <= 0) & (re_hi >= 0), 0.0, np.minimum(np.abs(re_lo), np.abs(re_hi)))
        im_lb = k_lo * np.minimum(i0, i1)  # Im s~ is unimodal: smallest at an end
        return np.sqrt(dist * dist + im_lb * im_lb)


def box_gain_bound(p_lo, p_hi, k_lo, k_hi, h_lo, h_hi, T: float, *, w_min: float = 1e-2, w_max: float = 1e4,
                   n_grid: int = 200, rtol: float = 1e-3, max_rounds: int = 40) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Proven ``sup_{w >= 0} 1 / f(w)`` for boxes given row by row (arrays of shape (n,)).

    Returns
    -------
    upper, lower : ndarray, shape (n,)
        ``upper`` bounds ``1 / f`` on all of ``[0, inf)`` (interval bounds on ``[0, w_min]``,
        between grid points and on ``[w_max, inf)``, bisected in ``log w`` until within
        ``rtol`` of the largest point value ``lower``); ``inf`` where ``f`` may vanish.
    """
    args = [np.atleast_1d(np.asarray(x, float)) for x in (p_lo, p_hi, k_lo, k_hi, h_lo, h_hi)]
    args = np.broadcast_arrays(*args)
    n = len(args[0])
    grid = np.geomspace(w_min, w_max, n_grid)
    ends = np.r_[0.0, grid, np.inf]
    rows = np.repeat(np.arange(n), len(ends) - 1)
    lo, hi = np.tile(ends[:-1], n), np.tile(ends[1:], n)
    pts = np.tile(grid, n)
    prow = np.repeat(np.arange(n), len(grid))
    with np.errstate(divide="ignore"):
        pv = 1.0 / _f_lower(pts, pts, *(a[prow] for a in args), T)
    lower = np.full(n, 0.0)
    np.maximum.at(lower, prow, pv)
    upper = np.full(n, 0.0)
    for round_ in range(int(max_rounds) + 1):
        with np.errstate(divide="ignore"):
            u = 1.0 / _f_lower(lo, hi, *(a[rows] for a in args), T)
        open_ = u > lower[rows] * (1.0 + rtol)
        if round_ == max_rounds:
            open_[:] = False
        np.maximum.at(upper, rows[~open_], u[~open_])
        if not open_.any():
            break
        lo, hi, rows = lo[open_], hi[open_], rows[open_]
        mid = np.where(lo == 0, 0.5 * hi, np.where(np.isinf(hi), 2.0 * lo, np.sqrt(lo * np.where(np.isinf(hi), 1.0, hi))))
        with np.errstate(divide="ignore"):
            mv = 1.0 / _f_lower(mid, mid, *(a[rows] for a in args), T)
        np.maximum.at(lower, rows, mv)
        lo, hi, rows = np.r_[lo, mid], np.r_[mid, hi], np.r_[rows, rows]
    return np.maximum(upper, lower), lower


@dataclass(frozen=True)
class BlendCaps:
    """Result of :func:`blend_caps` (arrays of shape (K,)).

    Attributes
    ----------
    cap : ndarray
        Largest weight the other clusters may carry when the cluster is the nearest
        (0: it flies alone; 1: any blend, of any number of clusters).
    ratio : ndarray
        Proven bound of the blend's residual gain over ``e_tol`` at ``cap`` (< 1 where
        ``cap > 0``).
    ratio_alone : ndarray
        The same bound for the cluster alone (``cap = 0``).
    applicable : bool
        Whether the gains are symmetric positive definite (otherwise every cap is 0).
    """

    cap: np.ndarray
    ratio: np.ndarray
    ratio_alone: np.ndarray
    applicable: bool


def _ratio(sp: PairSpectra, gm, ga, T, e_tol, lam, **grid):
    K = len(gm)
    d = np.arange(K)
    a_c, b_c, ka_c, kb_c = sp.kp_min[d, d], sp.kp_max[d, d], sp.kd_min[d, d], sp.kd_max[d, d]
    a_m, b_m = sp.kp_min.min(axis=1), sp.kp_max.max(axis=1)
    ka_m, kb_m = sp.kd_min.min(axis=1), sp.kd_max.max(axis=1)
    nu = np.where(d[:, None] == d[None, :], 0.0, sp.nu).max(axis=1)
    p_lo = a_c - lam * np.maximum(0.0, a_c - a_m)
    p_hi = b_c + lam * np.maximum(0.0, b_m - b_c)
    k_lo = ka_c - lam * np.maximum(0.0, ka_c - ka_m)
    k_hi = kb_c + lam * np.maximum(0.0, kb_m - kb_c)
    ok = gm < 1.0
    gmc = np.where(ok, gm, 0.0)
    h_lo, h_hi = 1.0 / (1.0 + gmc), 1.0 / (1.0 - gmc)
    G = ga / (1.0 - gmc) + lam * nu
    up, _ = box_gain_bound(p_lo, p_hi, k_lo, k_hi, h_lo, h_hi, T, **grid)
    return np.where(ok & (k_lo > 0) & (p_lo > 0), G * up / e_tol, np.inf)


def blend_caps(spectra: PairSpectra | None, gamma_m, gamma_a, T: float, e_tol: float, *, rounds: int = 12,
               **grid) -> BlendCaps:  # fmt: skip
    """Per top-1 cluster, the largest mass of the other clusters with a proven ratio < 1.

    Parameters
    ----------
    spectra : PairSpectra or None
        :func:`pair_spectra` of the design; None when its gains are not symmetric positive
        definite (the argument does not apply: every cap is 0).
    gamma_m, gamma_a : ndarray, shape (K,)
        Calibrated bounds.
    T, e_tol : float
        Derivative filter (s) and error tolerance.
    rounds : int
        Bisection steps on the cap (the returned cap is re-proven, never rounded up).
    """
    gm = np.asarray(gamma_m, float)
    ga = np.asarray(gamma_a, float)
    K = len(gm)
    if spectra is None:
        return BlendCaps(np.zeros(K), np.full(K, np.inf), np.full(K, np.inf), False)
    top = 1.0  # every blend: the bound does not depend on how many clusters share the rest
    alone = _ratio(spectra, gm, ga, T, e_tol, np.zeros(K), **grid)
    at_top = _ratio(spectra, gm, ga, T, e_tol, np.full(K, top), **grid)
    lo, hi = np.zeros(K), np.full(K, top)
    search = (alone < 1.0) & ~(at_top < 1.0)
    for _ in range(int(rounds)):
        if not search.any():
            break
        mid = 0.5 * (lo + hi)
        good = _ratio(spectra, gm, ga, T, e_tol, mid, **grid) < 1.0
        lo = np.where(search & good, mid, lo)
        hi = np.where(search & ~good, mid, hi)
    cap = np.where(at_top < 1.0, top, np.where(alone < 1.0, lo, 0.0))
    ratio = _ratio(spectra, gm, ga, T, e_tol, cap, **grid)
    bad = ~(ratio < 1.0) & (cap > 0)  # never: the bisection keeps proven values only
    cap = np.where(bad, 0.0, cap)
    ratio = np.where(bad, alone, ratio)
    return BlendCaps(cap, ratio, alone, True)


def cap_weights(clusters: np.ndarray, weights: np.ndarray, cap: np.ndarray | None) -> np.ndarray:
    """Blend weights (n, k), nearest first, with the mass of the others capped at
    ``cap[clusters[:, 0]]`` (scaled down together, the nearest cluster takes the rest).
    ``cap = None``: unchanged."""
    w = np.asarray(weights, float)
    if cap is None or w.shape[1] < 2:
        return w
    lam = np.asarray(cap, float)[np.asarray(clusters)[:, 0]]
    rest = w[:, 1:].sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(rest > lam, lam / rest, 1.0)
    out = w.copy()
    out[:, 1:] *= scale[:, None]
    out[:, 0] = np.where(rest > lam, 1.0 - out[:, 1:].sum(axis=1), w[:, 0])
    return out
