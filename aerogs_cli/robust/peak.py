"""The peak over frequency of the closed-form mu (:mod:`.closed_form`).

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
from ._ckernel import KERNELS, mu_kernel
from .closed_form import DEFAULT_CHUNK, _mu2_pairs_T
from .frequency import log_grid, merge_grids, refine_maxima, resonance_points, top_local_maxima
from .loops import DEFAULT_T, block_gains_sq_aligned, broadcast_gains, nominal_stable

__all__ = ["PeakMu", "peak_mu"]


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
