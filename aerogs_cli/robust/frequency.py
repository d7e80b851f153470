"""Frequency grids and vectorised refinement of the supremum of a frequency function.

A supremum over frequency found on a coarse grid can miss a sharp peak by a large
factor: a lightly damped resonance of relative half-width ``zeta`` falls between the
points of a log grid whose spacing is much larger than ``zeta``, and refining only the
largest grid point polishes the *wrong* (broad, low-frequency) peak.  The sup is
therefore computed in three steps:

1. a log-spaced grid (:func:`log_grid`) merged with a few points placed around every
   axis's resonance (:func:`resonance_points`), so that each sharp peak has at least
   one grid point inside its half-power band;
2. the few largest *local* maxima of the sampled function (:func:`top_local_maxima`);
3. a bracketed maximisation on ``log w`` started from each of them
   (:func:`refine_maxima`): Brent's method (golden section with safeguarded parabolic
   steps), run simultaneously on every bracket of every batch element with array
   operations only.  Each iteration calls the function once on an array of shape
   ``batch + (n_peaks,)``.

All frequencies are angular frequencies in rad/s.  Batch shapes follow the convention
of :mod:`aerogs_cli.robust.loops`: gains ``batch + (n_axes,)``, grids ``(nw,)`` or
``batch + (nw,)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..core.errors import InputError

__all__ = [
    "FrequencyGrid",
    "log_grid",
    "resonance_frequencies",
    "resonance_points",
    "merge_grids",
    "top_local_maxima",
    "refine_maxima",
    "grid_sup",
]

_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))
_SQRT_EPS = math.sqrt(np.finfo(float).eps)


def log_grid(w_min: float = 1e-2, w_max: float = 1e4, n: int = 80) -> np.ndarray:
    """Log-spaced frequency grid.

    Parameters
    ----------
    w_min, w_max : float
        Grid ends, rad/s, ``0 < w_min < w_max``.
    n : int
        Number of points, ``>= 2``.

    Returns
    -------
    w : numpy.ndarray, shape ``(n,)``
        Frequencies, rad/s, increasing.

    Raises
    ------
    InputError
        Bad ends or count.
    """
    if not (math.isfinite(w_min) and math.isfinite(w_max) and 0 < w_min < w_max):
        raise InputError(f"need 0 < w_min < w_max (got {w_min}, {w_max})")
    if int(n) != n or n < 2:
        raise InputError(f"a frequency grid needs an integer n >= 2 points (got {n})")
    return np.geomspace(w_min, w_max, int(n))


@dataclass(frozen=True)
class FrequencyGrid:
    """Where a supremum over frequency starts looking: the one description of the grid.

    Tune's search, its dense final grid, validate's dense recheck and the envelope
    coverage all take their frequencies from one of these (made from ``[tune]`` by
    :meth:`of`), so the ends, the counts and their names are spelled once.

    Attributes
    ----------
    w_min, w_max : float
        Ends of the log grid, rad/s, ``0 < w_min < w_max``.
    n_grid : int
        Log grid points, ``>= 2``.
    n_res : int
        Points per axis around its resonance (``0``: none).
    n_peaks : int
        Local maxima refined (``0``: none).
    """

    w_min: float
    w_max: float
    n_grid: int
    n_res: int
    n_peaks: int

    def __post_init__(self):
        log_grid(self.w_min, self.w_max, self.n_grid)  # the ends and the count are checked there
        for name in ("n_res", "n_peaks"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 0:
                raise InputError(f"{name} must be an integer >= 0 (got {getattr(self, name)})")

    @classmethod
    def of(cls, tune) -> "FrequencyGrid":
        """The search grid of a ``[tune]`` section (``n_resonance`` is :attr:`n_res`)."""
        return cls(tune.w_min, tune.w_max, tune.n_grid, tune.n_resonance, tune.n_peaks)

    def points(self) -> np.ndarray:
        """The log grid, shape ``(n_grid,)``, rad/s (:func:`log_grid`)."""
        return log_grid(self.w_min, self.w_max, self.n_grid)

    def denser(self, factor: int) -> "FrequencyGrid":
        """``factor`` times the log points and the resonance points (at least one per axis)."""
        return replace(self, n_grid=self.n_grid * factor, n_res=max(1, self.n_res) * factor)

    def with_(self, **changes) -> "FrequencyGrid":
        """The same grid with some fields changed."""
        return replace(self, **changes)

    def options(self) -> dict:
        """The grid as the keyword options of :func:`~aerogs_cli.robust.peak_mu`."""
        return dict(w_min=self.w_min, w_max=self.w_max, n_grid=self.n_grid, n_res=self.n_res, n_peaks=self.n_peaks)


def resonance_frequencies(Kp, Kd, T):
    """Resonance frequency and relative half-power half-width of every axis.

    The denominator ``D = s^2 + K(jw)`` of both blocks has its smallest modulus near the
    frequency ``w0`` where its real part vanishes,
    ``w0^2 = Re K(j w0) = Kp + Kd T w0^2 / (1 + w0^2 T^2)``; with ``x = w0^2`` this is
    the quadratic ``T^2 x^2 + (1 - Kp T^2 - Kd T) x - Kp = 0`` (solved in a cancellation
    free form; ``x = Kp`` for ``T = 0``).  Around ``w0`` the real part changes like
    ``-2 w0^2 (w/w0 - 1)`` while the imaginary part is ``Kd w0 / (1 + w0^2 T^2)``, so
    the relative half-width of the peak is ``zeta = |Kd| / (2 w0 (1 + w0^2 T^2))``.

    Parameters
    ----------
    Kp, Kd : numpy.ndarray, shape ``batch + (n_axes,)``
        PD gains (1/s^2, 1/s).  Axes without a positive root get ``w0 = nan``.
    T : float or numpy.ndarray broadcastable to ``Kp``
        Derivative filter time constant, s.

    Returns
    -------
    w0 : numpy.ndarray, shape ``batch + (n_axes,)``
        Resonance frequency, rad/s.
    zeta : numpy.ndarray, shape ``batch + (n_axes,)``
        Relative half-width (dimensionless, not clipped).
    """
    Kp = np.asarray(Kp, dtype=float)
    Kd = np.asarray(Kd, dtype=float)
    T = np.asarray(T, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        beta = 1.0 - Kp * T * T - Kd * T
        disc = np.sqrt(beta * beta + 4.0 * T * T * Kp)
        x = np.where(beta >= 0, 2.0 * Kp / (beta + disc), (disc - beta) / (2.0 * T * T))
        x = np.where(x > 0, x, np.nan)
        w0 = np.sqrt(x)
        zeta = np.abs(Kd) / (2.0 * w0 * (1.0 + x * T * T))
    return w0, zeta


def resonance_points(Kp, Kd, T, n_per_axis: int = 5, span: float = 2.0,
                     fill: float = 1.0):
    """Frequencies placed around each axis's resonance.

    ``n_per_axis`` points ``w0 exp(zeta_c u)``, ``u`` evenly spaced in ``[-span, span]``,
    where ``zeta_c`` is the relative half-width of :func:`resonance_frequencies`
    clipped to ``[1e-9, 0.5]``.

    Parameters
    ----------
    Kp, Kd : numpy.ndarray, shape ``batch + (n_axes,)``
    T : float or numpy.ndarray broadcastable to ``Kp``, s
    n_per_axis : int
        Points per axis (``0`` returns an empty last axis; ``1`` is ``w0`` alone).
    span : float
        Half-extent of the cluster in half-widths.
    fill : float
        Frequency (rad/s) used where an axis has no resonance (``Kp <= 0``).

    Returns
    -------
    w : numpy.ndarray, shape ``batch + (n_axes * n_per_axis,)``
        Frequencies, rad/s, not sorted.
    """
    Kp = np.asarray(Kp, dtype=float)
    if int(n_per_axis) != n_per_axis or n_per_axis < 0:
        raise InputError(f"n_per_axis must be an integer >= 0 (got {n_per_axis})")
    n_per_axis = int(n_per_axis)
    if n_per_axis == 0:
        return np.empty(Kp.shape[:-1] + (0,))
    w0, zeta = resonance_frequencies(Kp, Kd, T)
    z = np.clip(np.nan_to_num(zeta, nan=0.1), 1e-9, 0.5)
    u = np.linspace(-span, span, n_per_axis) if n_per_axis > 1 else np.zeros(1)
    w = w0[..., None] * np.exp(z[..., None] * u)
    w = np.where(np.isfinite(w) & (w > 0), w, fill)
    return w.reshape(Kp.shape[:-1] + (Kp.shape[-1] * n_per_axis,))


def merge_grids(*grids) -> np.ndarray:
    """Broadcast, concatenate and sort frequency grids along the last axis.

    Parameters
    ----------
    *grids : array_like, shapes ``(n_k,)`` or ``batch + (n_k,)``
        Frequencies, rad/s.

    Returns
    -------
    w : numpy.ndarray, shape ``batch + (sum n_k,)``
        Sorted along the last axis (duplicates are kept; they are harmless).
    """
    arrs = [np.atleast_1d(np.asarray(g, dtype=float)) for g in grids]
    batch = np.broadcast_shapes(*(a.shape[:-1] for a in arrs))
    arrs = [np.broadcast_to(a, batch + a.shape[-1:]) for a in arrs]
    w = np.concatenate(arrs, axis=-1)
    w.sort(axis=-1)
    return w


def top_local_maxima(f, n_peaks: int, rel_floor: float = 0.0):
    """Indices of the largest local maxima of sampled values along the last axis.

    A sample is a local maximum if it is ``>=`` both neighbours (one neighbour at the
    ends); of a plateau only the first sample counts.

    Parameters
    ----------
    f : numpy.ndarray, shape ``batch + (nw,)``
        Sampled values (``nan`` counts as ``-inf``).
    n_peaks : int
        How many maxima to return, ``>= 1``.
    rel_floor : float
        Maxima below ``rel_floor`` times the row maximum are dropped (``0`` keeps all).

    Returns
    -------
    idx : numpy.ndarray of int, shape ``batch + (k,)``
        ``k = min(n_peaks, nw)``, sorted by decreasing value; column 0 is the global
        maximum of the row.  Missing maxima are ``-1``.
    """
    f = np.where(np.isnan(f), -np.inf, f)
    nw = f.shape[-1]
    k = max(1, min(int(n_peaks), nw))
    is_max = np.ones(f.shape, dtype=bool)
    if nw > 1:
        is_max[..., 1:] &= f[..., 1:] > f[..., :-1]
        is_max[..., :-1] &= f[..., :-1] >= f[..., 1:]
    score = np.where(is_max, f, -np.inf)
    gmax = np.argmax(f, axis=-1)
    top = np.take_along_axis(f, gmax[..., None], axis=-1)
    floor = np.where(top > 0, rel_floor * top, -np.inf)
    out = np.empty(f.shape[:-1] + (k,), dtype=np.intp)
    out[..., 0] = gmax
    np.put_along_axis(score, gmax[..., None], -np.inf, axis=-1)
    for c in range(1, k):
        j = np.argmax(score, axis=-1)[..., None]
        v = np.take_along_axis(score, j, axis=-1)
        out[..., c:c + 1] = np.where(np.isfinite(v) & (v >= floor), j, -1)
        np.put_along_axis(score, j, -np.inf, axis=-1)
    return out


def refine_maxima(func, w, f, idx, *, xtol: float = 1e-6, max_iter: int = 40):
    """Maximise a function of ``log w`` around given grid maxima (vectorised Brent).

    For each selected sample ``j`` the bracket is ``[w[j-1], w[j+1]]`` (clipped at the
    grid ends, skipping duplicates of ``w[j]``) and the start point is ``w[j]`` with its
    known value.  Brent's method
    (the algorithm of :func:`scipy.optimize.fminbound`, applied to ``-func``) runs on
    all brackets of all batch elements at once.  Brackets that have converged are
    dropped, so each iteration evaluates ``func`` only at the still active points.

    Parameters
    ----------
    func : callable
        ``func(w, rows) -> values``: ``w`` (rad/s) and ``rows`` (int, index into the
        flattened batch) are 1-D arrays of one length; returns the 1-D values.  Must
        be the function that produced ``f``.
    w : numpy.ndarray, shape ``batch + (nw,)``
        Sorted sample frequencies, rad/s.
    f : numpy.ndarray, shape ``batch + (nw,)``
        The function at ``w`` (``nan`` counts as ``-inf``).
    idx : numpy.ndarray of int, shape ``batch + (k,)``
        Samples to refine (e.g. from :func:`top_local_maxima`); ``-1`` entries are
        skipped.
    xtol : float
        Absolute tolerance on ``ln w`` (i.e. relative tolerance on ``w``).
    max_iter : int
        Maximum number of refinement steps (function calls).

    Returns
    -------
    f_best : numpy.ndarray, shape ``batch``
        Largest value found (grid samples included), so never below ``max(f)``.
    w_best : numpy.ndarray, shape ``batch``
        Its frequency, rad/s.
    n_calls : int
        Number of refinement steps taken (vectorised calls of ``func``).
    """
    w = np.asarray(w, dtype=float)
    f = np.where(np.isnan(f), -np.inf, np.asarray(f, dtype=float))
    batch = w.shape[:-1]
    nw = w.shape[-1]
    k = idx.shape[-1]
    x_grid = np.log(w)
    skip = (idx < 0).reshape(-1)
    idx = np.where(idx < 0, 0, idx)
    xf = np.take_along_axis(x_grid, idx, axis=-1)
    # bracket: nearest grid points with a different frequency on either side
    i_lo = np.clip(idx - 1, 0, nw - 1)
    i_hi = np.clip(idx + 1, 0, nw - 1)
    for _ in range(nw):
        x_lo = np.take_along_axis(x_grid, i_lo, axis=-1)
        x_hi = np.take_along_axis(x_grid, i_hi, axis=-1)
        move_lo = (x_lo == xf) & (i_lo > 0)
        move_hi = (x_hi == xf) & (i_hi < nw - 1)
        if not (move_lo.any() or move_hi.any()):
            break
        i_lo = i_lo - move_lo
        i_hi = i_hi + move_hi
    a = x_lo.reshape(-1)
    b = x_hi.reshape(-1)
    xf = xf.reshape(-1)
    fx = -np.take_along_axis(f, idx, axis=-1).reshape(-1)  # minimise -func
    fx[skip] = np.inf  # never active, never selected
    n_pts = xf.size
    rows = np.repeat(np.arange(n_pts // max(k, 1)), k)
    ids = np.arange(n_pts)
    out_x = xf.copy()
    out_f = fx.copy()
    nfc = xf.copy()
    fulc = xf.copy()
    fnfc = fx.copy()
    ffulc = fx.copy()
    rat = np.zeros_like(xf)
    e = np.zeros_like(xf)
    n_calls = 0
    for _ in range(int(max_iter) + 1):
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * np.abs(xf) + xtol / 3.0
        tol2 = 2.0 * tol1
        active = (np.abs(xf - xm) > (tol2 - 0.5 * (b - a))) & np.isfinite(fx)
        if not active.all():
            done = ~active
            out_x[ids[done]] = xf[done]
            out_f[ids[done]] = fx[done]
            (ids, rows, a, b, xf, fx, nfc, fnfc, fulc, ffulc, rat, e, xm, tol1, tol2) = (
                v[active] for v in (ids, rows, a, b, xf, fx, nfc, fnfc, fulc, ffulc, rat,
                                    e, xm, tol1, tol2))
        if ids.size == 0 or n_calls >= max_iter:
            break
        # parabolic step candidate through (xf, nfc, fulc)
        r = (xf - nfc) * (fx - ffulc)
        q = (xf - fulc) * (fx - fnfc)
        p = (xf - fulc) * q - (xf - nfc) * r
        q = 2.0 * (q - r)
        p = np.where(q > 0.0, -p, p)
        q = np.abs(q)
        par_ok = ((np.abs(e) > tol1) & (np.abs(p) < np.abs(0.5 * q * e))
                  & (p > q * (a - xf)) & (p < q * (b - xf)))
        with np.errstate(divide="ignore", invalid="ignore"):
            rat_par = p / q
        x_par = xf + rat_par
        near_end = ((x_par - a) < tol2) | ((b - x_par) < tol2)
        si = np.sign(xm - xf) + ((xm - xf) == 0)
        rat_par = np.where(near_end, tol1 * si, rat_par)
        # golden-section step into the larger part of the bracket
        e_gold = np.where(xf >= xm, a - xf, b - xf)
        # parabolic branch: e <- previous step; golden branch: e <- a - x or b - x
        e = np.where(par_ok, rat, e_gold)
        rat = np.where(par_ok, rat_par, _GOLDEN * e_gold)
        si = np.sign(rat) + (rat == 0)
        x = xf + si * np.maximum(np.abs(rat), tol1)
        fu = -np.asarray(func(np.exp(x), rows), dtype=float)
        n_calls += 1
        fu = np.where(np.isnan(fu), np.inf, fu)

        better = fu <= fx
        worse = ~better
        right = x >= xf
        a = np.where(better & right, xf, np.where(worse & ~right, x, a))
        b = np.where(better & ~right, xf, np.where(worse & right, x, b))
        c1 = worse & ((fu <= fnfc) | (nfc == xf))
        c2 = worse & ~c1 & ((fu <= ffulc) | (fulc == xf) | (fulc == nfc))
        shift = better | c1
        fulc = np.where(shift, nfc, np.where(c2, x, fulc))
        ffulc = np.where(shift, fnfc, np.where(c2, fu, ffulc))
        nfc = np.where(better, xf, np.where(c1, x, nfc))
        fnfc = np.where(better, fx, np.where(c1, fu, fnfc))
        xf = np.where(better, x, xf)
        fx = np.where(better, fu, fx)
    out_x[ids] = xf
    out_f[ids] = fx

    vals = -out_f.reshape(batch + (k,))
    xs = out_x.reshape(batch + (k,))
    j = np.argmax(vals, axis=-1)[..., None]
    f_ref = np.take_along_axis(vals, j, axis=-1)[..., 0]
    w_ref = np.exp(np.take_along_axis(xs, j, axis=-1)[..., 0])
    jg = np.argmax(f, axis=-1)[..., None]
    f_grid = np.take_along_axis(f, jg, axis=-1)[..., 0]
    w_grid = np.take_along_axis(w, jg, axis=-1)[..., 0]
    use_ref = f_ref > f_grid
    return np.where(use_ref, f_ref, f_grid), np.where(use_ref, w_ref, w_grid), n_calls


def grid_sup(func, w, *, n_peaks: int = 3, rel_floor: float = 0.0, xtol: float = 1e-6,
             max_iter: int = 40, f=None):
    """Supremum of a function over a sorted grid, refining its top local maxima.

    Parameters
    ----------
    func : callable
        ``func(w, rows) -> values`` on 1-D arrays, as in :func:`refine_maxima`.
    w : numpy.ndarray, shape ``batch + (nw,)``
        Sorted frequencies, rad/s.
    n_peaks : int
        Local maxima refined per batch element (``0``: no refinement).
    rel_floor : float
        See :func:`top_local_maxima`.
    xtol, max_iter
        See :func:`refine_maxima`.
    f : numpy.ndarray, shape ``batch + (nw,)``, optional
        The function at ``w`` if already computed.

    Returns
    -------
    f_sup, w_sup : numpy.ndarray, shape ``batch``
        Supremum estimate (a value attained by the function) and its frequency, rad/s.
    """
    w = np.asarray(w, dtype=float)
    if f is None:
        rows = np.repeat(np.arange(int(np.prod(w.shape[:-1]))), w.shape[-1])
        f = np.asarray(func(w.reshape(-1), rows), dtype=float).reshape(w.shape)
    if n_peaks <= 0 or max_iter <= 0:
        fz = np.where(np.isnan(f), -np.inf, f)
        j = np.argmax(fz, axis=-1)[..., None]
        return (np.take_along_axis(fz, j, axis=-1)[..., 0],
                np.take_along_axis(w, j, axis=-1)[..., 0])
    idx = top_local_maxima(f, n_peaks, rel_floor)
    f_sup, w_sup, _ = refine_maxima(func, w, f, idx, xtol=xtol, max_iter=max_iter)
    return f_sup, w_sup
