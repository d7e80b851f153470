"""Exact closed-form mu of the two-full-block PD interconnection (its peak over w:
:mod:`.peak`).

The structure
-------------
With the axis blocks ``a_i, b_i`` of :mod:`aerogs_cli.robust.loops`, the analysed
matrix is ``M = diag(gm I, ga I) G`` with ``G = [[-diag a, -diag a], [diag b, diag b]]``
and the uncertainty ``Delta = diag(Delta_m, Delta_a)`` made of two full complex blocks
(``gm = gamma_m``, ``ga = gamma_a / e_tol``).  For two full blocks the D-scaled upper
bound ``min_D sigma_max(D M D^-1)`` equals mu.  With ``D = diag(I, d I)``, a permutation
turns ``D M D^-1`` into a block diagonal of the rank-one 2x2 matrices
``[-gm a_i; d ga b_i] [1, 1/d]``, so

    mu = min_{d>0} sqrt(1 + 1/d^2) max_i sqrt(gm^2 |a_i|^2 + d^2 ga^2 |b_i|^2).

Exact minimisation
------------------
Write ``t = d^2``, ``A_i = gm^2 |a_i|^2``, ``B_i = ga^2 |b_i|^2`` and
``g_i(t) = (A_i + B_i t)(1 + 1/t) = A_i + B_i + A_i/t + B_i t``.  Each ``g_i`` is convex
on ``t > 0`` with minimum ``m_i = (sqrt A_i + sqrt B_i)^2`` at ``t_i = sqrt(A_i/B_i)``,
and ``mu^2 = min_t max_i g_i(t)``.  Because the factor ``1 + 1/t`` is common, two
``g_i`` cross exactly where their lines ``A_i + B_i t`` cross, so the minimiser is one
of the 21 candidates (6 ``t_i`` plus 15 crossings) -- :func:`mu2_two_block` with
``method="candidates"`` evaluates ``max_i g_i`` at all of them.

The default ``method="pairs"`` gives the same number with less work.  The sub-level sets
``{t: g_i(t) <= c}`` are intervals and, by Helly's theorem on the line, intervals have a
common point iff every *pair* of them does.  Hence

    mu^2 = max_{i<j} min_t max(g_i, g_j),

and for one pair the answer is ``max(m_i, m_j)`` unless neither minimiser is feasible
for the other function (line ``j`` above line ``i`` at ``t_i`` *and* line ``i`` above
line ``j`` at ``t_j``), in which case it is the common value at the crossing of the two
lines.  This evaluates the same candidates but each against only one other line
(O(15) work per point instead of O(21 x 6)); both methods are exact and agree to
rounding.  Limits: ``A_i = 0`` or ``B_i = 0`` give ``t_i = 0`` or ``inf`` and are
handled by the sign tests; for one axis ``mu = gm |a| + ga |b|``.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError

__all__ = ["mu2_two_block", "mu_two_block", "DEFAULT_CHUNK"]

#: Frequency points (times axes) processed per chunk; keeps temporaries ~1 MB.
DEFAULT_CHUNK = 8192

_PAIRS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _pairs(n: int):
    if n not in _PAIRS:
        _PAIRS[n] = np.triu_indices(n, 1)
    return _PAIRS[n]


# --------------------------------------------------------------------------------------
# exact d-minimisation, axis-first layout: A, B of shape (n, m)
# --------------------------------------------------------------------------------------


def _mu2_pairs_T(A, B, want_t: bool = False):
    """mu^2 by the pairwise (Helly) reduction.  ``A, B``: shape ``(n, m)``, finite, >= 0."""
    n = A.shape[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        sa = np.sqrt(A)
        sb = np.sqrt(B)
        ti = sa / sb
        m = sa + sb
        m *= m
        iax = np.argmax(m, axis=0) if want_t else None
        best = m.max(axis=0)
        if n == 1:
            if want_t:
                return best, ti[0]
            return best, None
        iu, ju = _pairs(n)
        Ai = A[iu]
        Bi = B[iu]
        dA = A[ju]
        dA -= Ai
        dB = B[ju]
        dB -= Bi
        si = dB * ti[iu]
        si += dA
        sj = dB * ti[ju]
        sj += dA
        mask = si > 0
        mask &= sj < 0
        tx = np.divide(dA, dB, out=si)
        np.negative(tx, out=tx)
        v = Bi * tx
        v += Ai
        inv = np.divide(1.0, tx, out=sj)
        inv += 1.0
        v *= inv
        v[~mask] = 0.0
    if not want_t:
        return np.maximum(best, v.max(axis=0)), None
    ip = np.argmax(v, axis=0)
    cols = np.arange(A.shape[1])
    vbest = v[ip, cols]
    use_pair = vbest > best
    t = np.where(use_pair, tx[ip, cols], ti[iax, cols])
    return np.where(use_pair, vbest, best), t


def _mu2_candidates(A, B, want_t: bool = False):
    """mu^2 by evaluating ``max_i g_i`` at the 21 candidates.  ``A, B``: ``(m, n)``."""
    m_pts, n = A.shape
    with np.errstate(divide="ignore", invalid="ignore"):
        ti = np.sqrt(A / B)
        if n > 1:
            iu, ju = _pairs(n)
            tij = (A[:, iu] - A[:, ju]) / (B[:, ju] - B[:, iu])
            t = np.concatenate([ti, tij], axis=1)
        else:
            t = ti
    bad = ~((t > 0) & (t < np.inf))
    t = np.where(bad, 1.0, t)
    h = A[:, 0:1] + B[:, 0:1] * t
    tmp = np.empty_like(h)
    for k in range(1, n):
        np.multiply(B[:, k:k + 1], t, out=tmp)
        tmp += A[:, k:k + 1]
        np.maximum(h, tmp, out=h)
    f = h + h / t
    f[bad] = np.inf
    j = np.argmin(f, axis=1)
    rows = np.arange(m_pts)
    mu2 = f[rows, j]
    tbest = t[rows, j]
    # limits t -> inf (all B = 0) and t -> 0 (all A = 0): no finite candidate
    amax = A.max(axis=1)
    bmax = B.max(axis=1)
    zero_b = bmax == 0
    zero_a = (amax == 0) & ~zero_b
    mu2 = np.where(zero_b, amax, np.where(zero_a, bmax, mu2))
    tbest = np.where(zero_b, np.inf, np.where(zero_a, 0.0, tbest))
    return mu2, (tbest if want_t else None)


def mu2_two_block(A, B, *, method: str = "pairs", return_t: bool = False,
                  chunk: int = DEFAULT_CHUNK):
    """Exact ``mu^2 = min_{t>0} (1 + 1/t) max_i (A_i + B_i t)`` over a batch.

    Parameters
    ----------
    A, B : array_like, shape ``(..., n_axes)``
        ``A_i = gm^2 |a_i|^2`` and ``B_i = ga^2 |b_i|^2`` (non-negative), axes last.
    method : {"pairs", "candidates"}
        ``pairs``: Helly pairwise reduction (fast, default); ``candidates``: evaluate
        the 6 axis minimisers and the 15 line crossings.  Both are exact.
    return_t : bool
        Also return the minimising ``t = d^2`` (``inf`` if all ``B_i = 0``, ``0`` if all
        ``A_i = 0``, ``1`` if both vanish and any ``t`` is optimal).
    chunk : int
        Points processed at once (memory bound ``~ 40 * chunk * n_axes`` bytes).

    Returns
    -------
    mu2 : numpy.ndarray, shape ``(...)``
        Squared mu (``inf`` where an input is infinite).
    t : numpy.ndarray, shape ``(...)``
        Only with ``return_t``.

    Raises
    ------
    InputError
        Negative or nan entries, mismatched shapes or an unknown method.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.shape != B.shape or A.ndim < 1 or A.shape[-1] < 1:
        raise InputError(f"A {A.shape} and B {B.shape} must have one shape (..., n>=1)")
    if not ((A >= 0).all() and (B >= 0).all()):  # also rejects nan
        raise InputError("A and B must be non-negative numbers")
    if method not in ("pairs", "candidates"):
        raise InputError(f"unknown method {method!r} (pairs or candidates)")
    n = A.shape[-1]
    lead = A.shape[:-1]
    A2 = A.reshape(-1, n)
    B2 = B.reshape(-1, n)
    N = A2.shape[0]
    out = np.empty(N)
    tout = np.empty(N) if return_t else None
    step = max(1, int(chunk))
    for s in range(0, N, step):
        if method == "pairs":
            a = np.ascontiguousarray(A2[s:s + step].T)
            b = np.ascontiguousarray(B2[s:s + step].T)
            mu2, t = _mu2_pairs_T(a, b, return_t)
            inf_pts = np.isinf(a).any(axis=0) | np.isinf(b).any(axis=0)
        else:
            a = A2[s:s + step]
            b = B2[s:s + step]
            mu2, t = _mu2_candidates(a, b, return_t)
            inf_pts = np.isinf(a).any(axis=1) | np.isinf(b).any(axis=1)
        mu2[inf_pts] = np.inf
        out[s:s + step] = mu2
        if return_t:
            amax = A2[s:s + step].max(axis=1)
            bmax = B2[s:s + step].max(axis=1)
            # limits: no B -> t = inf, no A -> t = 0, nothing at all -> any t (1)
            t = np.where(bmax == 0, np.where(amax == 0, 1.0, np.inf),
                         np.where(amax == 0, 0.0, t))
            tout[s:s + step] = t
    if return_t:
        return out.reshape(lead), tout.reshape(lead)
    return out.reshape(lead)


def mu_two_block(gm, ga, a, b, *, method: str = "pairs", return_d: bool = False):
    """Exact mu of ``diag(gm I, ga I) G`` for two full complex blocks.

    Parameters
    ----------
    gm, ga : float or array_like broadcastable to ``a.shape[:-1]``
        Block scales (``gm = gamma_m``, ``ga = gamma_a / e_tol``), ``>= 0``.
    a, b : array_like of complex, shape ``(..., n_axes)``
        Axis blocks ``a_i(jw)``, ``b_i(jw)`` (e.g. :func:`~aerogs_cli.robust.loops.pd_blocks`
        output, shape ``batch + (nw, n_axes)``).
    method : {"pairs", "candidates"}
        See :func:`mu2_two_block`.
    return_d : bool
        Also return the optimal scaling ``d`` of ``D = diag(I, d I)`` in
        ``sigma_max(D M D^-1)``.

    Returns
    -------
    mu : numpy.ndarray, shape ``(...)``
        The structured singular value (dimensionless).
    d : numpy.ndarray, shape ``(...)``
        Only with ``return_d``.
    """
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape or a.ndim < 1:
        raise InputError(f"a {a.shape} and b {b.shape} must have the same shape (..., n)")
    gm = np.asarray(gm, dtype=float)
    ga = np.asarray(ga, dtype=float)
    if np.any(~np.isfinite(gm)) or np.any(gm < 0) or np.any(~np.isfinite(ga)) or np.any(ga < 0):
        raise InputError("gm and ga must be finite and >= 0")
    try:
        A = (gm * gm)[..., None] * (a.real ** 2 + a.imag ** 2)
        B = (ga * ga)[..., None] * (b.real ** 2 + b.imag ** 2)
        A, B = np.broadcast_arrays(A, B)
    except ValueError as exc:
        raise InputError("gm, ga do not broadcast with the blocks") from exc
    if return_d:
        mu2, t = mu2_two_block(A, B, method=method, return_t=True)
        return np.sqrt(mu2), np.sqrt(t)
    return np.sqrt(mu2_two_block(A, B, method=method))
