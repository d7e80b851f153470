"""Exact closed-form mu of the two-full-block PD interconnection, and its peak over w.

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

Peak over frequency
-------------------
:func:`peak_mu` evaluates mu on a log grid merged with points around every axis's
resonance, then refines the few largest local maxima on ``log w`` (see
:mod:`aerogs_cli.robust.frequency`).  It returns ``beta = 1 / sup_w mu`` and the
stability-only margin ``beta_stab = 1 / (gm sup_w max_i |a_i|)``.  Everything is
vectorised over arbitrary leading batch dimensions and processed in chunks of a few
thousand frequency points so the temporaries stay in cache.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from .frequency import log_grid, merge_grids, refine_maxima, resonance_points, top_local_maxima
from ._ckernel import KERNELS, mu_kernel
from .loops import DEFAULT_T, block_gains_sq_aligned, broadcast_gains, nominal_stable

__all__ = [
    "mu2_two_block",
    "mu_two_block",
    "PeakMu",
    "peak_mu",
]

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


# --------------------------------------------------------------------------------------
# peak over frequency
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PeakMu:
    """Result of :func:`peak_mu`; every array has the batch shape of the gains.

    Attributes
    ----------
    mu_peak : numpy.ndarray
        ``sup_w mu(w)`` (``inf`` for nominally unstable loops).
    w_peak : numpy.ndarray
        Frequency of the peak, rad/s (``nan`` if unstable).
    beta : numpy.ndarray
        Robustness margin ``1 / mu_peak`` (``0`` if unstable, ``inf`` if mu is 0).
    a_peak : numpy.ndarray
        ``sup_w max_i |a_i(jw)|`` (complementary-sensitivity peak; ``nan`` if unstable).
    w_a_peak : numpy.ndarray
        Its frequency, rad/s (``nan`` if unstable).
    beta_stab : numpy.ndarray
        Stability-only margin ``1 / (gm a_peak)`` (``0`` if unstable).
    stable : numpy.ndarray of bool
        Nominal Routh-Hurwitz stability of all axes.
    n_eval : int
        Upper bound on the frequencies at which mu was evaluated per batch element:
        grid points plus refinement steps times refined maxima (converged brackets
        stop early, so the mean is lower).
    """

    mu_peak: np.ndarray
    w_peak: np.ndarray
    beta: np.ndarray
    a_peak: np.ndarray
    w_a_peak: np.ndarray
    beta_stab: np.ndarray
    stable: np.ndarray
    n_eval: int


class _Evaluator:
    """Chunked evaluation of mu and max_i |a_i| for the rows of a flattened batch.

    Gains are stored axis-first, shape ``(n, rows)``.  :meth:`grid` evaluates per-row
    grids ``w`` of shape ``(rows, m)``; :meth:`points` evaluates scattered points
    ``(w[p], rows[p])`` (used by the refinement, which only keeps active points).
    """

    def __init__(self, Kp, Kd, T, gm, ga, chunk, kernel=None):
        n = Kp.shape[-1]
        self.n = n
        self.Kp = np.ascontiguousarray(Kp.reshape(-1, n).T, dtype=float)
        self.Kd = np.ascontiguousarray(Kd.reshape(-1, n).T, dtype=float)
        self.T = np.ascontiguousarray(T.reshape(-1, n).T, dtype=float)
        self.gm2 = np.ascontiguousarray((gm * gm).reshape(-1), dtype=float)
        self.ga2 = np.ascontiguousarray((ga * ga).reshape(-1), dtype=float)
        self.chunk = max(1, int(chunk))
        # the C transcription of grid/points (same bits), unless kernel="numpy" or no compiler
        self.c = mu_kernel(kernel) if 1 <= n <= 16 else None

    def _ptr(self, a):
        return self.c[0].cast("double *", a.ctypes.data)

    def _grid_c(self, w, stability):
        rows, m = w.shape
        w = np.ascontiguousarray(w, dtype=float)
        mu = np.empty((rows, m))
        amax = np.empty((rows, m)) if stability else None
        work = np.empty(4 * self.n * max(m, 1))
        ffi, lib = self.c
        p = self._ptr
        rc = lib.ag_mu_grid(self.n, rows, m, p(self.Kp), p(self.Kd), p(self.T), p(self.gm2), p(self.ga2), p(w),
                            p(mu), p(amax) if stability else ffi.NULL, p(work))  # fmt: skip
        assert rc == 0
        return mu, amax

    def _points_c(self, w, rows, what):
        w = np.ascontiguousarray(w, dtype=float)
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        out = np.empty(w.shape)
        ffi, lib = self.c
        p = self._ptr
        rc = lib.ag_mu_points(self.n, self.Kp.shape[1], p(self.Kp), p(self.Kd), p(self.T), p(self.gm2), p(self.ga2),
                              w.size, p(w), ffi.cast("long long *", rows.ctypes.data), 1 if what == "a" else 0,
                              p(out))  # fmt: skip
        assert rc == 0
        return out

    @staticmethod
    def _blocks(Kp, Kd, T, w):
        """|a|^2 and |b|^2; gains (n, ...) and w (...) broadcast to (n, ...)."""
        return block_gains_sq_aligned(Kp, Kd, T, w[None])

    def _mu(self, a2, b2, gm2, ga2):
        """mu from |a|^2, |b|^2 of shape (n, P) and scales of shape (P,)."""
        A = a2 * gm2
        B = b2 * ga2
        bad = ~(np.isfinite(A).all(axis=0) & np.isfinite(B).all(axis=0))
        if bad.any():
            A[:, bad] = 0.0
            B[:, bad] = 0.0
        mu2, _ = _mu2_pairs_T(A, B)
        mu2[bad] = np.inf
        return np.sqrt(mu2, out=mu2)

    def grid(self, w, stability: bool = True):
        """mu and max_i |a_i| on per-row grids ``w`` of shape ``(rows, m)`` (``amax`` is
        ``None`` without ``stability``).

        mu is exact wherever it can be the row's grid maximum.  Elsewhere its cheap
        lower bound ``max_i (sqrt A_i + sqrt B_i)`` is returned: a point whose upper
        bound ``sqrt(max_i A_i) + sqrt(max_i B_i)`` is below the largest lower bound of
        its row cannot be the maximum, so the exact minimisation is skipped there.
        """
        if self.c is not None:
            return self._grid_c(w, stability)
        rows, m = w.shape
        mu = np.empty((rows, m))
        amax = np.empty((rows, m)) if stability else None
        step = max(1, self.chunk // max(m, 1))
        for r0 in range(0, rows, step):
            r1 = min(rows, r0 + step)
            sl = slice(r0, r1)
            a2, b2 = self._blocks(self.Kp[:, sl, None], self.Kd[:, sl, None],
                                  self.T[:, sl, None], w[sl])
            if stability:
                np.sqrt(a2.max(axis=0), out=amax[sl])
            A = a2 * self.gm2[None, sl, None]
            B = b2 * self.ga2[None, sl, None]
            with np.errstate(invalid="ignore"):
                sa = np.sqrt(A)
                sb = np.sqrt(B)
                lower = (sa + sb).max(axis=0)
                upper = sa.max(axis=0) + sb.max(axis=0)
            lower = np.where(np.isnan(lower), np.inf, lower)
            upper = np.where(np.isnan(upper), np.inf, upper)
            tau = lower.max(axis=1, keepdims=True)
            keep = upper > lower  # lower == upper: the bound is exact already
            keep &= upper >= tau * (1.0 - 1e-12)
            keep &= np.isfinite(upper)
            block = lower
            if keep.any():
                kf = keep.reshape(-1)
                An = A.reshape(self.n, -1)[:, kf]
                Bn = B.reshape(self.n, -1)[:, kf]
                mu2, _ = _mu2_pairs_T(An, Bn)
                block[keep] = np.sqrt(mu2)
            mu[sl] = block
        return mu, amax

    def points(self, w, rows, what="mu"):
        """mu (``what="mu"``) or max_i |a_i| (``what="a"``) at 1-D points."""
        if self.c is not None:
            return self._points_c(w, rows, what)
        out = np.empty(w.shape)
        step = self.chunk
        for s0 in range(0, w.size, step):
            sl = slice(s0, s0 + step)
            r = rows[sl]
            a2, b2 = self._blocks(self.Kp[:, r], self.Kd[:, r], self.T[:, r], w[sl])
            if what == "a":
                out[sl] = np.sqrt(a2.max(axis=0))
            else:
                out[sl] = self._mu(a2, b2, self.gm2[r], self.ga2[r])
        return out


def peak_mu(Kp, Kd, T=DEFAULT_T, gm=1.0, ga=1.0, *, w_min: float = 1e-2,
            w_max: float = 1e4, n_grid: int = 80, n_res: int = 5, res_span: float = 2.0,
            n_peaks: int = 3, rel_floor: float = 0.5, xtol: float = 1e-6,
            max_iter: int = 40, chunk: int = DEFAULT_CHUNK, stability: bool = True,
            kernel: str | None = None) -> PeakMu:
    """Peak of the closed-form mu over frequency, robustness and stability margins.

    Parameters
    ----------
    Kp, Kd : array_like, shape ``batch + (n_axes,)``
        PD gains per axis (1/s^2, 1/s); e.g. ``(clusters, candidates, 6)``.
    T : float or array_like broadcastable to ``Kp``
        Derivative filter time constant, s.
    gm, ga : float or array_like broadcastable to ``batch``
        Block scales ``gamma_m`` and ``gamma_a / e_tol`` (finite, >= 0).
    w_min, w_max : float
        Ends of the log grid, rad/s.
    n_grid : int
        Log grid points (shared by the batch).
    n_res : int
        Points per axis around its resonance (``0`` disables them).
    res_span : float
        Half-extent of each resonance cluster in peak half-widths.
    n_peaks : int
        Local maxima refined per batch element (``0`` disables refinement).
    rel_floor : float
        Local maxima below ``rel_floor`` times the grid maximum are not refined.  A
        sharp resonance is sampled by the resonance points at >= ~0.9 of its height and
        a broad peak by the log grid, so a lower local maximum cannot hold the sup.
    xtol : float
        Refinement tolerance on ``ln w``.
    max_iter : int
        Maximum refinement steps (one vectorised evaluation each).
    chunk : int
        Frequency points per chunk of the evaluation (memory ~ ``100 * chunk * n_axes``
        bytes).
    stability : bool
        Also compute the stability-only peak (``a_peak``, ``w_a_peak``, ``beta_stab``);
        without it those are ``nan`` and only mu is computed (what a search needs).
        mu is the same either way.
    kernel : {"c", "numpy"}, optional
        How mu is evaluated at the frequency points: the C transcription of the numpy
        evaluator (default, ``$AEROGS_MU_KERNEL`` overrides; numpy when no C compiler is
        found) or numpy itself.  Both give the same bits.

    Returns
    -------
    PeakMu
        ``mu_peak``, ``w_peak``, ``beta``, ``a_peak``, ``w_a_peak``, ``beta_stab``,
        ``stable`` with the batch shape, and ``n_eval``.  Nominally unstable loops
        (Routh-Hurwitz, checked first) are not analysed: ``mu_peak = inf``,
        ``beta = beta_stab = 0``, frequencies ``nan``.

    Raises
    ------
    InputError
        Bad gains, scales or grid options.

    Notes
    -----
    The supremum is taken over the log grid on ``[w_min, w_max]`` plus the resonance
    points (which may lie outside it) and the refinement around the grid's local
    maxima.  The reported peaks are values attained at a frequency, i.e. lower
    estimates of the true supremum that converge to it as the grid is refined.
    """
    Kp, Kd, T = broadcast_gains(Kp, Kd, T)
    batch = Kp.shape[:-1]
    gm = np.asarray(gm, dtype=float)
    ga = np.asarray(ga, dtype=float)
    if np.any(~np.isfinite(gm)) or np.any(gm < 0) or np.any(~np.isfinite(ga)) or np.any(ga < 0):
        raise InputError("gm and ga must be finite and >= 0")
    try:
        gm = np.broadcast_to(gm, batch)
        ga = np.broadcast_to(ga, batch)
    except ValueError as exc:
        raise InputError(f"gm {gm.shape}, ga {ga.shape} do not broadcast to {batch}") from exc
    for name, val in (("n_peaks", n_peaks), ("max_iter", max_iter), ("n_res", n_res)):
        if int(val) != val or val < 0:
            raise InputError(f"{name} must be an integer >= 0 (got {val})")
    if kernel is not None and kernel not in KERNELS:
        raise InputError(f"unknown mu kernel {kernel!r} ({' or '.join(KERNELS)})")
    if not (xtol > 0 and 0 <= rel_floor <= 1 and res_span > 0 and chunk >= 1):
        raise InputError("need xtol > 0, 0 <= rel_floor <= 1, res_span > 0, chunk >= 1")
    base = log_grid(w_min, w_max, n_grid)
    n = Kp.shape[-1]
    n_rows = int(np.prod(batch, dtype=int))
    stable = nominal_stable(Kp, Kd, T).reshape(-1)
    rows = np.flatnonzero(stable)  # unstable loops are not analysed
    Kp2 = Kp.reshape(-1, n)[rows]
    Kd2 = Kd.reshape(-1, n)[rows]
    T2 = T.reshape(-1, n)[rows]
    gm2 = gm.reshape(-1)[rows]
    ga2 = ga.reshape(-1)[rows]

    res = resonance_points(Kp2, Kd2, T2, n_res, res_span, fill=base[0])
    w = merge_grids(base, res)
    ev = _Evaluator(Kp2, Kd2, T2, gm2, ga2, chunk, kernel)
    mu_grid, a_grid = ev.grid(w, stability)
    n_eval = w.shape[-1]

    if n_peaks > 0 and max_iter > 0 and rows.size:
        idx = top_local_maxima(mu_grid, n_peaks, rel_floor)
        mu_s, w_s, calls = refine_maxima(ev.points, w, mu_grid, idx, xtol=xtol,
                                         max_iter=max_iter)
        n_eval += calls * idx.shape[-1]
        if stability:
            idx_a = top_local_maxima(a_grid, n_peaks, rel_floor)
            a_s, wa_s, _ = refine_maxima(lambda x, r: ev.points(x, r, "a"), w, a_grid,
                                         idx_a, xtol=xtol, max_iter=max_iter)
    else:
        sel = np.arange(rows.size)
        j = np.argmax(np.where(np.isnan(mu_grid), -np.inf, mu_grid), axis=-1)
        mu_s, w_s = mu_grid[sel, j], w[sel, j]
        if stability:
            ja = np.argmax(np.where(np.isnan(a_grid), -np.inf, a_grid), axis=-1)
            a_s, wa_s = a_grid[sel, ja], w[sel, ja]
    if not stability:
        a_s = wa_s = np.full(rows.size, np.nan)

    mu_pk = np.full(n_rows, np.inf)
    w_pk = np.full(n_rows, np.nan)
    a_pk = np.full(n_rows, np.nan)
    w_apk = np.full(n_rows, np.nan)
    beta = np.zeros(n_rows)
    beta_stab = np.zeros(n_rows)
    mu_pk[rows], w_pk[rows], a_pk[rows], w_apk[rows] = mu_s, w_s, a_s, wa_s
    with np.errstate(divide="ignore"):
        beta[rows] = 1.0 / mu_s
        beta_stab[rows] = 1.0 / (gm2 * a_s)
    if not stability:
        beta_stab[:] = np.nan

    def shape(x):
        return np.asarray(x).reshape(batch)

    return PeakMu(mu_peak=shape(mu_pk), w_peak=shape(w_pk), beta=shape(beta),
                  a_peak=shape(a_pk), w_a_peak=shape(w_apk), beta_stab=shape(beta_stab),
                  stable=shape(stable), n_eval=int(n_eval))
