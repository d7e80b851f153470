"""Per-axis PD loops on a double integrator: frequency blocks and nominal stability.

Every axis ``i`` of a cluster's decoupled loop is the plant ``1/s^2`` under the filtered
PD controller

    K_i(s) = Kp_i + Kd_i s / (T s + 1),

with ``T`` the derivative filter time constant (s).  The two blocks of the uncertainty
interconnection (paper eq. 17) are

    a_i(s) = K_i / (s^2 + K_i)      (complementary sensitivity),
    b_i(s) = 1 / (s^2 + K_i)        (plant times sensitivity),

and the 12x12 interconnection of the six axes is

    G(s) = [[-diag(a), -diag(a)],
            [ diag(b),  diag(b)]].

Shape convention
----------------
Gains ``Kp``, ``Kd`` (and ``T`` if it is not a scalar) have shape ``batch + (n_axes,)``:
the **last axis is the loop axis** and any leading dimensions are a batch (e.g.
``(clusters, candidates)``).  Frequencies ``w`` (rad/s) have shape ``(nw,)`` (one grid
shared by the batch) or ``batch + (nw,)`` (one grid per batch element).  Frequency
responses are returned with shape ``batch + (nw, n_axes)``: frequency second to last,
loop axis last, so that reductions over the axes (the closed-form mu) are over the
contiguous last axis.

Everything here is computed in real arithmetic where possible (``s = j w``):

    K(jw)   = Kp + Kd T w^2 / (1 + w^2 T^2)  +  j Kd w / (1 + w^2 T^2)
    D(jw)   = s^2 + K = (Re K - w^2) + j Im K
    |b|^2   = 1 / |D|^2,     |a|^2 = |K|^2 / |D|^2.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError

__all__ = [
    "DEFAULT_T",
    "broadcast_gains",
    "pd_blocks",
    "pd_block_gains_sq",
    "interconnection",
    "closed_loop_poly",
    "nominal_stable",
]

#: Default derivative filter time constant, s.
DEFAULT_T = 0.01


def _finite_array(x, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a real numeric array") from exc
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr


def broadcast_gains(Kp, Kd, T=DEFAULT_T):
    """Validate and broadcast the PD gains to one common shape.

    Parameters
    ----------
    Kp, Kd : array_like, shape ``batch + (n_axes,)``
        Proportional gain (1/s^2) and derivative gain (1/s) per loop axis.  A scalar is
        one axis.
    T : float or array_like, broadcastable to ``Kp``
        Derivative filter time constant, s (``T >= 0``; ``T = 0`` is the unfiltered PD).

    Returns
    -------
    Kp, Kd, T : numpy.ndarray
        Float arrays of the common shape ``batch + (n_axes,)``.

    Raises
    ------
    InputError
        Non-numeric, non-finite or non-broadcastable input, or a negative ``T``.
    """
    Kp = np.atleast_1d(_finite_array(Kp, "Kp"))
    Kd = np.atleast_1d(_finite_array(Kd, "Kd"))
    T = _finite_array(T, "T")
    if np.any(T < 0):
        raise InputError("the derivative filter time constant T must be >= 0")
    try:
        Kp, Kd, T = np.broadcast_arrays(Kp, Kd, T)
    except ValueError as exc:
        raise InputError(
            f"Kp {Kp.shape}, Kd {Kd.shape} and T {T.shape} do not broadcast"
        ) from exc
    return Kp, Kd, T


def _check_w(w) -> np.ndarray:
    w = np.atleast_1d(_finite_array(w, "w"))
    if np.any(w < 0):
        raise InputError("frequencies w must be >= 0 rad/s")
    return w


def _freq_parts(Kp, Kd, T, w):
    """Real and imaginary parts of K(jw) and D(jw) with broadcasting.

    ``Kp``, ``Kd``, ``T`` have shape ``batch + (n,)``; ``w`` has shape ``(nw,)`` or
    ``batch + (nw,)``.  Returns ``ReK, ImK, ReD`` of shape ``batch + (nw, n)``.
    """
    wc = w[..., :, None]
    w2 = wc * wc
    Tc = T[..., None, :]
    inv = 1.0 / (1.0 + w2 * (Tc * Tc))
    kd_inv = Kd[..., None, :] * inv
    re_k = Kp[..., None, :] + kd_inv * Tc * w2
    im_k = kd_inv * wc
    re_d = re_k - w2
    return re_k, im_k, re_d


def pd_blocks(Kp, Kd, T, w):
    """Complex frequency responses ``a_i(jw)`` and ``b_i(jw)`` of every axis.

    Parameters
    ----------
    Kp, Kd : array_like, shape ``batch + (n_axes,)``
        PD gains per axis (1/s^2 and 1/s).
    T : float or array_like, broadcastable to ``Kp``
        Derivative filter time constant, s.
    w : array_like, shape ``(nw,)`` or ``batch + (nw,)``
        Angular frequencies, rad/s (``>= 0``).

    Returns
    -------
    a, b : numpy.ndarray of complex, shape ``batch + (nw, n_axes)``
        ``a = K/(s^2+K)`` and ``b = 1/(s^2+K)`` at ``s = j w``.  Entries are ``inf`` or
        ``nan`` where ``s^2 + K(jw) = 0`` exactly (e.g. ``w = 0`` with ``Kp = 0``).

    Raises
    ------
    InputError
        Bad gains or frequencies (see :func:`broadcast_gains`), or shapes that do not
        broadcast.
    """
    Kp, Kd, T = broadcast_gains(Kp, Kd, T)
    w = _check_w(w)
    try:
        re_k, im_k, re_d = _freq_parts(Kp, Kd, T, w)
    except ValueError as exc:
        raise InputError(f"w {w.shape} does not broadcast with the gains {Kp.shape}") from exc
    with np.errstate(divide="ignore", invalid="ignore"):
        den = re_d + 1j * im_k
        b = 1.0 / den
        a = (re_k + 1j * im_k) * b
    return a, b


def pd_block_gains_sq(Kp, Kd, T, w):
    """Squared magnitudes ``|a_i(jw)|^2`` and ``|b_i(jw)|^2`` in real arithmetic.

    Same parameters and shapes as :func:`pd_blocks`; this is the fast path used by the
    closed-form mu (no complex numbers, no square roots).

    Returns
    -------
    a2, b2 : numpy.ndarray of float, shape ``batch + (nw, n_axes)``
        ``|a|^2`` and ``|b|^2`` (dimensionless and s^4 respectively).
    """
    Kp, Kd, T = broadcast_gains(Kp, Kd, T)
    w = _check_w(w)
    try:
        return _gains_sq(Kp, Kd, T, w)
    except ValueError as exc:
        raise InputError(f"w {w.shape} does not broadcast with the gains {Kp.shape}") from exc


def _gains_sq(Kp, Kd, T, w):
    """Unchecked core of :func:`pd_block_gains_sq` (inputs already validated)."""
    return block_gains_sq_aligned(Kp[..., None, :], Kd[..., None, :], T[..., None, :], w[..., :, None])


def block_gains_sq_aligned(Kp, Kd, T, w):
    """``|a|^2`` and ``|b|^2`` for arrays already aligned for broadcasting (any layout).

    The one place the squared block magnitudes are computed; callers choose the axis
    layout (axes last here, axes first in the closed-form evaluator).
    """
    w2 = w * w
    inv = 1.0 / (1.0 + w2 * (T * T))
    kd = Kd * inv
    re_k = Kp + kd * T * w2
    im_k = kd * w
    re_d = re_k - w2
    im2 = im_k * im_k
    with np.errstate(divide="ignore", invalid="ignore"):
        b2 = 1.0 / (re_d * re_d + im2)
    re_k *= re_k
    re_k += im2
    re_k *= b2
    return re_k, b2


def interconnection(a, b, gm=1.0, ga=1.0):
    """The scaled interconnection ``diag(gm I, ga I) G`` from the axis blocks.

    Parameters
    ----------
    a, b : array_like of complex, shape ``(..., n_axes)``
        Axis blocks at one or more frequencies (e.g. from :func:`pd_blocks`).
    gm, ga : float or array_like broadcastable to ``a.shape[:-1]``
        Scales of the first (``Delta_m``) and second (``Delta_a``) uncertainty block;
        ``gm = gamma_m`` and ``ga = gamma_a / e_tol`` for the paper's structure.

    Returns
    -------
    M : numpy.ndarray of complex, shape ``(..., 2 n_axes, 2 n_axes)``
        ``[[-gm diag(a), -gm diag(a)], [ga diag(b), ga diag(b)]]`` (paper eq. 17 with the
        uncertainty weights applied on the output side).
    """
    a = np.asarray(a, dtype=complex)
    b = np.asarray(b, dtype=complex)
    if a.shape != b.shape or a.ndim < 1:
        raise InputError(f"a {a.shape} and b {b.shape} must have the same shape (..., n)")
    gm = np.asarray(gm, dtype=float)[..., None]
    ga = np.asarray(ga, dtype=float)[..., None]
    n = a.shape[-1]
    da = np.zeros(a.shape + (n,), dtype=complex)
    db = np.zeros(a.shape + (n,), dtype=complex)
    idx = np.arange(n)
    da[..., idx, idx] = -gm * a
    db[..., idx, idx] = ga * b
    top = np.concatenate([da, da], axis=-1)
    bottom = np.concatenate([db, db], axis=-1)
    return np.concatenate([top, bottom], axis=-2)


def closed_loop_poly(Kp, Kd, T=DEFAULT_T):
    """Coefficients of the closed-loop characteristic polynomial of every axis.

    ``(s^2 + K(s)) (T s + 1) = T s^3 + s^2 + (Kp T + Kd) s + Kp``.

    Parameters
    ----------
    Kp, Kd : array_like, shape ``batch + (n_axes,)``
    T : float or array_like broadcastable to ``Kp``, s

    Returns
    -------
    coeffs : numpy.ndarray, shape ``batch + (n_axes, 4)``
        ``[T, 1, Kp T + Kd, Kp]``, highest power first.
    """
    Kp, Kd, T = broadcast_gains(Kp, Kd, T)
    return np.stack([T, np.ones_like(Kp), Kp * T + Kd, Kp], axis=-1)


def nominal_stable(Kp, Kd, T=DEFAULT_T, *, per_axis: bool = False):
    """Routh-Hurwitz test of the nominal closed loops.

    The cubic ``a3 s^3 + a2 s^2 + a1 s + a0`` with ``a3 = T >= 0`` is Hurwitz iff
    ``a2, a1, a0 > 0`` and ``a2 a1 > a3 a0`` (for ``T = 0`` this reduces to the
    quadratic's test).  For this loop that is ``Kp > 0`` and ``Kd > 0``, but the general
    Routh conditions are evaluated.

    Parameters
    ----------
    Kp, Kd : array_like, shape ``batch + (n_axes,)``
    T : float or array_like broadcastable to ``Kp``, s
    per_axis : bool, optional
        Return one flag per axis instead of one per batch element.

    Returns
    -------
    stable : numpy.ndarray of bool
        Shape ``batch`` (all axes stable) or ``batch + (n_axes,)`` if ``per_axis``.
        Marginal cases (a pole on the imaginary axis) are reported unstable.
    """
    c = closed_loop_poly(Kp, Kd, T)
    a3, a2, a1, a0 = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    ok = (a2 > 0) & (a1 > 0) & (a0 > 0) & (a3 >= 0) & (a2 * a1 > a3 * a0)
    return ok if per_axis else np.all(ok, axis=-1)
