"""The D-scaled upper bound of the structured singular value for full complex blocks
(Osborne balancing, then a smooth minimisation of ``sigma_max(D M D^-1)`` over ``log d``),
and the block-structure helpers the lower bound (:mod:`.ssv`) shares."""

from __future__ import annotations

import math

import numpy as np

from ..core.errors import InputError

__all__ = ["Structure", "check_blocks", "scaled", "upper_bound"]

_LOG_D_MAX = 50.0  # |log d_k| bound (d up to ~5e21)


def check_blocks(M, block_sizes):
    try:
        M = np.asarray(M, dtype=complex)
    except (TypeError, ValueError) as exc:
        raise InputError("M must be a numeric matrix") from exc
    if M.ndim != 2 or M.shape[0] != M.shape[1] or M.shape[0] == 0:
        raise InputError(f"M must be a non-empty square matrix (got shape {M.shape})")
    if not np.all(np.isfinite(M)):
        raise InputError("M must be finite")
    try:
        sizes = tuple(int(s) for s in block_sizes)
    except (TypeError, ValueError) as exc:
        raise InputError("block_sizes must be a sequence of positive integers") from exc
    if not sizes or any(s < 1 for s in sizes) or any(s != b for s, b in zip(sizes, block_sizes)):
        raise InputError(f"block_sizes must be positive integers (got {block_sizes})")
    if sum(sizes) != M.shape[0]:
        raise InputError(f"block sizes {sizes} do not add up to the size {M.shape[0]} of M")
    return M, sizes


class Structure:
    def __init__(self, sizes):
        self.sizes = sizes
        self.k = len(sizes)
        self.offsets = np.concatenate([[0], np.cumsum(sizes)])
        self.blk = np.repeat(np.arange(self.k), sizes)
        self.slices = [slice(int(self.offsets[i]), int(self.offsets[i + 1]))
                       for i in range(self.k)]

    def block_norms2(self, v):
        """Squared norms of the block parts of the columns of v, shape (k, cols)."""
        return np.add.reduceat(np.abs(v) ** 2, self.offsets[:-1], axis=0)


def scaled(M, st, x_full):
    e = np.exp(x_full[st.blk])
    return (e[:, None] / e[None, :]) * M


def _sigma_max(M, st, x_full):
    return float(np.linalg.norm(scaled(M, st, x_full), 2))


def _full(x):
    return np.concatenate([[0.0], x])


def _osborne(M, st, sweeps=60):
    """Log-scales minimising the Frobenius norm of the block-norm matrix."""
    N2 = np.empty((st.k, st.k))
    for i, si in enumerate(st.slices):
        for j, sj in enumerate(st.slices):
            N2[i, j] = np.sum(np.abs(M[si, sj]) ** 2)
    np.fill_diagonal(N2, 0.0)
    if not N2.max() > 0:  # block diagonal: every scaling is optimal
        return np.zeros(st.k)
    eps = 1e-30 * N2.max()
    d2 = np.ones(st.k)
    for _ in range(sweeps):
        old = d2.copy()
        for i in range(st.k):
            r = np.sum(N2[i] / d2) + eps
            c = np.sum(N2[:, i] * d2) + eps
            d2[i] = math.sqrt(c / r)
        d2 /= d2[0]
        d2 = np.clip(d2, math.exp(-2 * _LOG_D_MAX), math.exp(2 * _LOG_D_MAX))
        if np.max(np.abs(np.log(d2 / old))) < 1e-10:
            break
    return 0.5 * np.log(d2)


def _schatten(M, st, p):
    """Smooth log Schatten-p norm of D M D^-1 and its gradient in x (x_0 fixed)."""

    def fun(x):
        A = scaled(M, st, _full(x))
        U, s, Vh = np.linalg.svd(A)
        if s[0] == 0:
            return 0.0, np.zeros_like(x)
        r = (s / s[0]) ** p
        tot = r.sum()
        val = math.log(s[0]) + math.log(tot) / p
        wts = r / tot
        gu = st.block_norms2(U)  # (k, n): ||P_k u_i||^2
        gv = st.block_norms2(Vh.conj().T)
        grad = (gu - gv) @ wts
        return val, grad[1:]

    return fun


def upper_bound(M, st, d0=None):
    """Minimise sigma_max(D M D^-1) over the log-scales; returns (sigma, x_full)."""
    from scipy import optimize  # here: scipy.optimize takes a third of a second to import

    if st.k == 1:
        x = np.zeros(1)
        return _sigma_max(M, st, x), x
    x0 = _osborne(M, st) if d0 is None else np.log(np.asarray(d0, float) / d0[0])

    def f(x):
        return math.log(max(_sigma_max(M, st, _full(x)), 1e-300))

    best_x = x0[1:].copy()
    best_f = f(best_x)
    if d0 is not None:
        xo = _osborne(M, st)[1:]
        fo = f(xo)
        if fo < best_f:
            best_x, best_f = xo, fo

    if st.k == 2:
        c = float(best_x[0])
        half = 8.0
        for _ in range(8):
            lo, hi = max(c - half, -_LOG_D_MAX), min(c + half, _LOG_D_MAX)
            res = optimize.minimize_scalar(lambda t: f(np.array([t])), bounds=(lo, hi),
                                           method="bounded",
                                           options={"xatol": 1e-12, "maxiter": 500})
            if res.fun < best_f:
                best_x, best_f = np.array([res.x]), float(res.fun)
            at_edge = (res.x - lo < 1e-3 * half and lo > -_LOG_D_MAX) or (
                hi - res.x < 1e-3 * half and hi < _LOG_D_MAX)
            if not at_edge:
                break
            c, half = float(res.x), 4.0 * half
    else:
        x = best_x.copy()
        for p in (2.0, 8.0, 32.0, 128.0, 512.0, 2048.0, 8192.0, 32768.0):
            res = optimize.minimize(_schatten(M, st, p), x, jac=True, method="BFGS",
                                    options={"gtol": 1e-12, "maxiter": 200})
            x = np.clip(res.x, -_LOG_D_MAX, _LOG_D_MAX)
            fx = f(x)
            if fx < best_f:
                best_x, best_f = x.copy(), fx
        k1 = best_x.size
        simplex = np.vstack([best_x] + [best_x + 1e-3 * np.eye(k1)[i] for i in range(k1)])
        res = optimize.minimize(f, best_x, method="Nelder-Mead",
                                options={"initial_simplex": simplex, "xatol": 1e-11,
                                         "fatol": 1e-15, "maxfev": 400 * (k1 + 1)})
        if res.fun < best_f:
            best_x, best_f = np.asarray(res.x), float(res.fun)
    x_full = _full(best_x)
    return _sigma_max(M, st, x_full), x_full
