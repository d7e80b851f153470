"""Upper bounds on ``sup_w mu(w)`` over *every* frequency, not only over a grid.

A peak found on a grid (even refined around its local maxima) is a value attained at
some frequency: a lower estimate of the supremum.  "mu < 1 at all frequencies" needs a
bound on each interval between grid points.  Two are used here, both rigorous:

Diagonal PD loops (closed form)
-------------------------------
Per axis, ``K(jw) = Kp + Kd jw / (1 + jw T)`` has ``Re K = Kp + Kd T w^2 / (1 + w^2 T^2)``
increasing in ``w`` and ``Im K = Kd w / (1 + w^2 T^2)`` increasing up to ``1/T`` and
decreasing after (``Kp > 0``, ``Kd >= 0``, ``T >= 0``).  On ``[l, h]`` this gives, by
interval arithmetic,

    Re D = Re K - w^2  in  [Re K(l) - h^2, Re K(h) - l^2],
    Im D = Im K        >=  min(Im K(l), Im K(h)),
    |K|^2              <=  Re K(h)^2 + max_[l,h] Im K^2,

so ``|b|^2 = 1/|D|^2 <= 1 / (dist(0, Re D box)^2 + min Im D^2)`` and
``|a|^2 = |K|^2 |b|^2`` is bounded by the product.  The closed-form
``mu^2 = min_t max_i (A_i + B_i t)(1 + 1/t)`` is non-decreasing in every ``A_i`` and
``B_i``, so mu evaluated at the per-axis upper bounds bounds mu on the whole interval.
:func:`certified_peak_mu` starts from the grid of :func:`~aerogs_cli.robust.peak_mu`
(intervals ``[0, w_0]``, between grid points and ``[w_last, inf)``), bisects (in
``log w``) every interval whose bound exceeds the best attained value by more than
``rtol``, and returns the largest interval bound: an upper bound of the supremum over
all ``w >= 0``, within ``rtol`` of the attained lower value when the refinement converges.

Full gain matrices (a blended law)
----------------------------------
``B(w) = (K(w) - w^2 I)^-1``, ``A(w) = I + w^2 B(w)``.  For ``w`` in ``[w0, w1]``,
``K(w) - w^2 I = K(w0) - w0^2 I + E`` with
``||E|| <= ||Kd|| (w1 - w0) + (w1^2 - w0^2) =: e`` (because
``|jw/(1+jwT) - jw0/(1+jw0T)| <= |w - w0|``), so with ``b0 = ||B(w0)||`` and
``b0 e < 1`` (Neumann series, ``B(w) = (I + B(w0) E)^-1 B(w0)``):

    ||B(w)|| <= b0 / (1 - b0 e),   ||B(w) - B(w0)|| <= b0^2 e / (1 - b0 e),
    ||A(w) - A(w0)|| <= (w1^2 - w0^2) ||B(w)|| + w0^2 ||B(w) - B(w0)||,

(the same from the other end ``w1``, with ``w1^2`` in the last term), and both
``gm ||A|| + ga ||B||`` and, for a fixed ``d``,

``sqrt(1 + 1/d^2) (sigma([gm A; d ga B])(w0) + sqrt(gm^2 dA^2 + d^2 ga^2 dB^2))`` bound
mu on the interval (any ``d`` bounds the two-full-block mu).
:func:`interval_bound_full` evaluates that bound; :mod:`aerogs_cli.validation.coverage` bisects with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from .closed_form import _mu2_pairs_T
from .peak import peak_mu
from .frequency import log_grid, merge_grids, resonance_points
from .loops import DEFAULT_T, block_gains_sq_aligned, broadcast_gains, nominal_stable

__all__ = ["axis_interval_bounds", "CertifiedPeak", "certified_peak_mu", "interval_bound_full"]


def _rek(Kp, Kd, T, w):
    with np.errstate(invalid="ignore", over="ignore"):
        w2 = w * w
        r = Kp + Kd * T * w2 / (1.0 + w2 * T * T)
    # w = inf: Kp + Kd / T (T > 0), inf (T = 0, Kd > 0), Kp (Kd = 0)
    lim = np.where(T > 0, Kp + Kd / np.where(T > 0, T, 1.0), np.where(Kd > 0, np.inf, Kp))
    return np.where(np.isinf(w), lim, np.where(np.isnan(r), lim, r))


def _imk(Kd, T, w):
    with np.errstate(invalid="ignore", over="ignore"):
        r = Kd * w / (1.0 + w * w * T * T)
    lim = np.where(T > 0, 0.0, np.where(Kd > 0, np.inf, 0.0))
    return np.where(np.isinf(w), lim, np.where(np.isnan(r), lim, r))


def axis_interval_bounds(Kp, Kd, T, lo, hi):
    """Upper bounds of ``|a_i(jw)|^2`` and ``|b_i(jw)|^2`` over ``w`` in ``[lo, hi]``.

    Parameters
    ----------
    Kp, Kd, T : ndarray, broadcastable (``Kp > 0``, ``Kd >= 0``, ``T >= 0``)
        Gains of each axis (1/s^2, 1/s) and the filter constant (s).
    lo, hi : ndarray, broadcastable, ``0 <= lo <= hi <= inf``
        Interval ends, rad/s.

    Returns
    -------
    a2, b2 : ndarray
        Bounds (``inf`` where the interval may hold a zero of ``D``).
    """
    Kp, Kd, T, lo, hi = np.broadcast_arrays(*(np.asarray(x, float) for x in (Kp, Kd, T, lo, hi)))
    rk_lo, rk_hi = _rek(Kp, Kd, T, lo), _rek(Kp, Kd, T, hi)
    ik_lo, ik_hi = _imk(Kd, T, lo), _imk(Kd, T, hi)
    with np.errstate(invalid="ignore", over="ignore"):
        w_top = np.where(T > 0, 1.0 / np.where(T > 0, T, 1.0), np.inf)
        ik_max = _imk(Kd, T, np.clip(w_top, lo, hi))
        ik_min = np.minimum(ik_lo, ik_hi)
        re_lo = rk_lo - hi * hi  # -inf for hi = inf
        re_hi = rk_hi - lo * lo
        re_min = np.where((re_lo <= 0) & (re_hi >= 0), 0.0, np.minimum(np.abs(re_lo), np.abs(re_hi)))
        d2 = re_min * re_min + ik_min * ik_min
        k2 = rk_hi * rk_hi + ik_max * ik_max
        b2 = np.where(d2 > 0, 1.0 / d2, np.inf)
        a2 = np.where(d2 > 0, k2 / d2, np.inf)
        # w -> inf with finite K: |a|^2 <= |K|^2 / (w^2 - Re K)^2 -> 0, handled by d2 = inf
        a2 = np.where(np.isinf(d2) & np.isfinite(k2), 0.0, a2)
        b2 = np.where(np.isinf(d2), 0.0, b2)
    return a2, b2


def _mu_from(A, B):
    """mu from per-axis ``A = gm^2 |a|^2``, ``B = ga^2 |b|^2`` of shape (P, n)."""
    bad = ~(np.isfinite(A).all(axis=1) & np.isfinite(B).all(axis=1))
    A = np.where(bad[:, None], 0.0, A)
    B = np.where(bad[:, None], 0.0, B)
    mu2, _ = _mu2_pairs_T(np.ascontiguousarray(A.T), np.ascontiguousarray(B.T))
    mu2 = np.where(bad, np.inf, mu2)
    return np.sqrt(mu2)


@dataclass(frozen=True)
class CertifiedPeak:
    """Result of :func:`certified_peak_mu` (arrays of the gains' batch shape).

    Attributes
    ----------
    upper : ndarray
        Proven upper bound of ``sup_{w >= 0} mu(w)`` (``inf`` for nominally unstable loops
        or where the refinement could not close an interval).
    lower : ndarray
        Largest mu attained (a frequency's exact value): ``lower <= sup <= upper``.
    w_lower : ndarray
        Frequency of ``lower``, rad/s.
    intervals : int
        Intervals bounded in all (work measure).
    """

    upper: np.ndarray
    lower: np.ndarray
    w_lower: np.ndarray
    intervals: int


def certified_peak_mu(Kp, Kd, T=DEFAULT_T, gm=1.0, ga=1.0, *, w_min: float = 1e-2, w_max: float = 1e4,
                      n_grid: int = 80, n_res: int = 5, n_peaks: int = 3, rtol: float = 1e-3,
                      max_rounds: int = 40, kernel: str | None = None) -> CertifiedPeak:  # fmt: skip
    """Upper bound of ``sup_w mu(w)`` over all ``w >= 0`` (module docstring), with the
    refined peak of :func:`~aerogs_cli.robust.peak_mu` as the attained lower value.

    Parameters are those of :func:`~aerogs_cli.robust.peak_mu`; ``rtol`` is the relative
    gap ``upper / lower - 1`` the bisection aims at, ``max_rounds`` its number of halvings.
    """
    if not (rtol > 0 and int(max_rounds) == max_rounds and max_rounds >= 0):
        raise InputError(f"need rtol > 0 and an integer max_rounds >= 0 (got {rtol}, {max_rounds})")
    Kp, Kd, T = broadcast_gains(Kp, Kd, T)
    batch = Kp.shape[:-1]
    n = Kp.shape[-1]
    pk = peak_mu(Kp, Kd, T, gm, ga, w_min=w_min, w_max=w_max, n_grid=n_grid, n_res=n_res, n_peaks=n_peaks,
                 stability=False, kernel=kernel)  # fmt: skip
    gm = np.broadcast_to(np.asarray(gm, float), batch).reshape(-1)
    ga = np.broadcast_to(np.asarray(ga, float), batch).reshape(-1)
    stable = nominal_stable(Kp, Kd, T).reshape(-1)
    rows = np.flatnonzero(stable)
    Kp2, Kd2, T2 = (x.reshape(-1, n)[rows] for x in (Kp, Kd, T))
    lower = pk.mu_peak.reshape(-1)[rows].copy()
    w_low = pk.w_peak.reshape(-1)[rows].copy()
    upper = np.full(len(rows), -np.inf)
    # the starting intervals: the peak's grid, its refined peak, 0 and infinity
    grid = merge_grids(log_grid(w_min, w_max, n_grid), resonance_points(Kp2, Kd2, T2, n_res, fill=w_min),
                       np.where(np.isfinite(w_low), w_low, w_min)[:, None])  # fmt: skip
    ends = np.concatenate([np.zeros((len(rows), 1)), grid, np.full((len(rows), 1), np.inf)], axis=1)
    r_idx = np.repeat(np.arange(len(rows)), ends.shape[1] - 1)
    lo = ends[:, :-1].reshape(-1)
    hi = ends[:, 1:].reshape(-1)
    total = 0
    gm2, ga2 = (gm[rows] ** 2), (ga[rows] ** 2)
    for round_ in range(int(max_rounds) + 1):
        total += len(lo)
        a2, b2 = axis_interval_bounds(Kp2[r_idx], Kd2[r_idx], T2[r_idx], lo[:, None], hi[:, None])
        A, B = a2 * gm2[r_idx, None], b2 * ga2[r_idx, None]
        thr = lower[r_idx] * (1.0 + rtol)
        # cheap first: mu <= sqrt(max A) + sqrt(max B); the exact form only where that is not enough
        u = np.sqrt(A.max(axis=1)) + np.sqrt(B.max(axis=1))
        need = u > thr
        if need.any():
            u[need] = _mu_from(A[need], B[need])
        open_ = u > thr
        if round_ == max_rounds:
            np.maximum.at(upper, r_idx, u)
            break
        # closed intervals are done: their bound counts as it is
        np.maximum.at(upper, r_idx[~open_], u[~open_])
        if not open_.any():
            break
        lo, hi, r_idx = lo[open_], hi[open_], r_idx[open_]
        # split: geometric midpoint (arithmetic from 0, doubling towards infinity)
        mid = np.where(lo == 0, 0.5 * hi, np.where(np.isinf(hi), 2.0 * lo, np.sqrt(lo * np.where(np.isinf(hi), 1.0, hi))))
        # the midpoint's exact value raises the attained lower value
        pa2, pb2 = block_gains_sq_aligned(Kp2[r_idx].T, Kd2[r_idx].T, T2[r_idx].T, mid[None])
        mu_mid = _mu_from(pa2.T * gm2[r_idx, None], pb2.T * ga2[r_idx, None])
        better = np.full(len(rows), -np.inf)
        np.maximum.at(better, r_idx, mu_mid)
        gain = better > lower
        if gain.any():
            for r in np.flatnonzero(gain):  # rare: only where the refined peak was not the sup
                m = r_idx == r
                j = np.argmax(np.where(m, mu_mid, -np.inf))
                lower[r], w_low[r] = mu_mid[j], mid[j]
        lo, hi, r_idx = np.r_[lo, mid], np.r_[mid, hi], np.r_[r_idx, r_idx]
    upper = np.maximum(upper, lower)
    out_u = np.full(len(stable), np.inf)
    out_l = np.full(len(stable), np.inf)
    out_w = np.full(len(stable), np.nan)
    out_u[rows], out_l[rows], out_w[rows] = upper, lower, w_low
    return CertifiedPeak(out_u.reshape(batch), out_l.reshape(batch), out_w.reshape(batch), int(total))


def interval_bound_full(Kd_norm, w0, w1, sigma_ref, b_ref, gm, ga, d, *, w_ref=None):
    """Bound of ``sqrt(1 + 1/d^2) sigma_max([gm A; d ga B])`` over ``w`` in ``[w0, w1]``
    from the loop evaluated at one end ``w_ref`` (``w0`` by default, or ``w1``).

    Parameters
    ----------
    Kd_norm : ndarray
        ``||Kd||`` (spectral norm) of each loop, 1/s.
    w0, w1 : ndarray
        Interval ends, rad/s.
    sigma_ref : ndarray
        ``sigma_max([gm A; d ga B])`` at ``w_ref``.
    b_ref : ndarray
        ``||B(w_ref)||``.
    gm, ga, d : ndarray
        Block scales and the D-scale used at ``w_ref``.

    Returns
    -------
    ndarray
        The bound (``inf`` where ``||B(w_ref)|| e >= 1``: the interval must be split).
    """
    w_ref = w0 if w_ref is None else w_ref
    e = Kd_norm * (w1 - w0) + (w1 * w1 - w0 * w0)
    q = b_ref * e
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        bw = np.where(q < 1.0, b_ref / (1.0 - q), np.inf)
        dB = np.where(q < 1.0, b_ref * q / (1.0 - q), np.inf)
        # A(w) - A(w_ref) = (w^2 - w_ref^2) B(w) + w_ref^2 (B(w) - B(w_ref))
        dA = (w1 * w1 - w0 * w0) * bw + w_ref * w_ref * dB
        s = sigma_ref + np.sqrt((gm * dA) ** 2 + (d * ga * dB) ** 2)
        out = np.sqrt(1.0 + 1.0 / (d * d)) * s
    return np.where(q < 1.0, out, np.inf)
