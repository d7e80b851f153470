"""Upper and lower bounds of the structured singular value for full complex blocks.

Problem
-------
For a square complex matrix ``M`` (n x n) and the set of block-diagonal perturbations
``Delta = diag(Delta_1, ..., Delta_K)`` whose blocks are *full complex* square matrices
of sizes ``n_1, ..., n_K`` (``sum n_k = n``), the structured singular value is

    mu(M) = 1 / min{ ||Delta||_2 : det(I - M Delta) = 0 }      (0 if no Delta works).

It cannot be computed exactly in general, but it is bracketed by

    max_{||Delta|| <= 1} rho(M Delta)  =  mu(M)  <=  inf_D sigma_max(D M D^-1),

where ``D = diag(d_1 I_{n_1}, ..., d_K I_{n_K})`` with ``d_k > 0`` (``D`` commutes with
every ``Delta``, so scaling does not change mu).  The left-hand side is an equality
but the maximisation is not concave, so any perturbation we find only gives a *lower*
bound; the right-hand side is a convex problem and gives the *upper* bound.  The
upper bound equals mu when ``2 S + F <= 3`` (``S`` repeated-scalar, ``F`` full blocks),
i.e. here for up to three full blocks.

Upper bound
-----------
``log sigma_max(e^X M e^-X)`` is a convex function of the real diagonal ``X`` (Sezginer
and Overton), so a local minimiser over ``x_k = log d_k`` (``x_1 = 0`` fixes the scale)
is global.  The minimisation runs in three stages:

1. *Osborne balancing* of the K x K matrix of block Frobenius norms ``N_kl``: cyclic
   exact minimisation of ``sum N_kl^2 d_k^2 / d_l^2`` in one ``d_k`` at a time
   (``d_k^4 = sum_l N_lk^2 d_l^2 / sum_l N_kl^2 / d_l^2``).  This is cheap and usually
   close to optimal.
2. For two blocks the problem is a convex function of one variable, minimised by
   Brent's bounded method to ``1e-12`` in ``log d`` (the bracket is widened if the
   minimum sits on its edge, e.g. block-triangular ``M``).  For more blocks the
   non-smooth maximum singular value is replaced by the smooth log Schatten-p norm
   ``(1/p) log sum_i sigma_i^p``, which overestimates ``log sigma_max`` by at most
   ``log(n)/p``; it is minimised by BFGS with its exact gradient
   ``sum_i w_i (||P_k u_i||^2 - ||P_k v_i||^2)`` (``u_i, v_i`` singular vectors,
   ``P_k`` the projector on block k, ``w_i`` the soft-max weights) for increasing ``p``
   up to ``2^15``, each stage warm-started from the previous one.
3. A Nelder-Mead polish of the true ``sigma_max`` from the best point.

Whatever the optimiser does, the reported upper bound is ``sigma_max(D M D^-1)``
evaluated at the returned ``D``, so it is always a valid bound.

Lower bound
-----------
A perturbation with ``||Delta_k|| <= 1`` gives ``mu >= rho(M Delta)``, and then
``Delta / lambda`` (``lambda`` the eigenvalue of largest modulus) is a destabilising
perturbation of norm ``1 / rho``: ``det(I - M Delta / lambda) = 0``.  Rank-one blocks
``Delta_k = w_k a_k^H / (||w_k|| ||a_k||)`` suffice, and a local maximum of ``rho``
satisfies the fixed point of the power iteration of Packard, Fan and Doyle, which is
run from several starts:

    a = M b / ||M b||,                    z_k = (||w_k|| / ||a_k||) a_k,
    w = M^H z / ||M^H z||,                b_k = (||a_k|| / ||w_k||) w_k.

At a fixed point ``M Delta a = beta a`` with ``beta = ||M b||``.  Every iterate is
certified by an eigenvalue computation of ``M Delta``, so the bound never depends on
convergence.  Starts: the singular vectors of ``D M D^-1`` at the optimal ``D``
(mapped back as ``b = D^-1 v``, ``w = D v``) and random vectors.  In addition the
perturbation is built directly from the top singular subspace of ``D M D^-1``: at the
optimum of the upper bound, a combination ``u = U c``, ``v = V c`` with
``||P_k u|| = ||P_k v||`` for all blocks gives ``Delta_k = v_k u_k^H / (sigma ||u_k||^2)``
with ``||Delta|| = 1/sigma`` and ``Delta u = v / sigma``, so ``D M D^-1 Delta u = u``:
the lower bound *equals* the upper bound.  For two blocks and an interior optimum such
a ``c`` exists (optimality says the Hermitian form ``c^H (U^H P_1 U - V^H P_1 V) c``
takes both signs on the top singular subspace ``U, V``) and is computed
from the extreme eigenvectors of that form.  With a simple top singular value the
optimality condition itself gives ``||P_k u|| = ||P_k v||`` for every block.  This is
why the two bounds coincide to rounding for the two-block interconnection of the PD
loops (the repeated case occurs when the optimum is a crossing of two axes).

References: A. Packard and J. Doyle, "The complex structured singular value",
Automatica 29 (1993); A. Packard, M. Fan and J. Doyle, "A power method for the
structured singular value", CDC 1988; A. Sezginer and M. Overton, "The largest
singular value of e^X A e^-X is convex on convex sets of commuting matrices", IEEE TAC
35 (1990).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

__all__ = ["MuBounds", "MuSweep", "mu_bounds", "mu_sweep"]

_LOG_D_MAX = 50.0  # |log d_k| bound (d up to ~5e21)


@dataclass(frozen=True)
class MuBounds:
    """Bounds of the structured singular value of one matrix.

    Attributes
    ----------
    upper : float
        ``sigma_max(D M D^-1)`` at the returned scales (a valid upper bound).
    lower : float
        ``rho(M Delta_1)`` for a perturbation with unit-norm blocks (a valid lower
        bound); ``0`` if none was found (e.g. ``M = 0``).
    d : numpy.ndarray, shape ``(n_blocks,)``
        Positive D-scales per block, normalised to ``d[0] = 1``; ``D`` repeats
        ``d[k]`` over the rows of block ``k``.
    delta : numpy.ndarray of complex, shape ``(n, n)``, or None
        Block-diagonal destabilising perturbation, ``||delta||_2 = 1 / lower`` and
        ``det(I - M delta) = 0`` up to rounding; ``None`` if ``lower == 0``.
    block_sizes : tuple of int
        The structure.
    """

    upper: float
    lower: float
    d: np.ndarray
    delta: np.ndarray | None
    block_sizes: tuple[int, ...]

    @property
    def gap(self) -> float:
        """Relative gap ``(upper - lower) / upper`` (0 when ``upper`` is 0)."""
        return 0.0 if self.upper == 0 else (self.upper - self.lower) / self.upper


@dataclass(frozen=True)
class MuSweep:
    """Bounds over a frequency sweep (see :func:`mu_sweep`).

    Attributes
    ----------
    w : numpy.ndarray, shape ``(nw,)``
        Frequencies, rad/s.
    upper, lower : numpy.ndarray, shape ``(nw,)``
        Bounds per frequency.
    d : numpy.ndarray, shape ``(nw, n_blocks)``
        D-scales per frequency.
    w_crit : float
        Critical frequency, rad/s: where the lower bound peaks.
    mu_crit : float
        Peak of the lower bound (``lower`` at ``w_crit``).
    delta_crit : numpy.ndarray of complex, shape ``(n, n)``, or None
        Destabilising perturbation at ``w_crit``, norm ``1 / mu_crit``.
    upper_peak : float
        Peak of the upper bound over the sweep.
    w_upper_peak : float
        Its frequency, rad/s.
    """

    w: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    d: np.ndarray
    w_crit: float
    mu_crit: float
    delta_crit: np.ndarray | None
    upper_peak: float
    w_upper_peak: float


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


def _check(M, block_sizes):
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


class _Structure:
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


def _scaled(M, st, x_full):
    e = np.exp(x_full[st.blk])
    return (e[:, None] / e[None, :]) * M


def _sigma_max(M, st, x_full):
    return float(np.linalg.norm(_scaled(M, st, x_full), 2))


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
        A = _scaled(M, st, _full(x))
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


def _upper_bound(M, st, d0=None):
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


def _delta_from(st, a, w):
    """Unit-norm rank-one blocks mapping the a-blocks onto the w-directions."""
    n = a.size
    delta = np.zeros((n, n), dtype=complex)
    for sl in st.slices:
        aj, wj = a[sl], w[sl]
        na, nw = np.linalg.norm(aj), np.linalg.norm(wj)
        if na > 0 and nw > 0:
            delta[sl, sl] = np.outer(wj / nw, (aj / na).conj())
    return delta


def _certify(M, delta):
    """rho(M delta) and the destabilising delta / lambda."""
    lam = np.linalg.eigvals(M @ delta)
    i = int(np.argmax(np.abs(lam)))
    rho = float(abs(lam[i]))
    if rho == 0:
        return 0.0, None
    return rho, delta / lam[i]


def _power(M, st, b, w, max_iter, tol):
    """Packard-Fan-Doyle power iteration; returns the best certified (rho, delta)."""
    tiny = 1e-300
    best = (0.0, None)
    MH = M.conj().T
    b = b / max(np.linalg.norm(b), tiny)
    w = w / max(np.linalg.norm(w), tiny)
    prev = -1.0
    stall = 0
    for _ in range(max_iter):
        a = M @ b
        na = np.linalg.norm(a)
        if na == 0:
            break
        a /= na
        wn = np.sqrt(st.block_norms2(w[:, None])[:, 0])
        an = np.sqrt(st.block_norms2(a[:, None])[:, 0])
        z = a * (wn / np.maximum(an, tiny))[st.blk]
        w = MH @ z
        nw = np.linalg.norm(w)
        if nw == 0:
            break
        w /= nw
        wn = np.sqrt(st.block_norms2(w[:, None])[:, 0])
        b = w * (an / np.maximum(wn, tiny))[st.blk]
        rho, dstab = _certify(M, _delta_from(st, a, w))
        if rho > best[0]:
            best = (rho, dstab)
        if abs(rho - prev) <= tol * max(rho, tiny):
            stall += 1
            if stall >= 3:
                break
        else:
            stall = 0
        prev = rho
    return best


def _from_singular_subspace(M, st, x_full, sigma):
    """Perturbation built from the top singular subspace of D M D^-1."""
    A = _scaled(M, st, x_full)
    U, s, Vh = np.linalg.svd(A)
    V = Vh.conj().T
    r = int(np.sum(s >= s[0] * (1.0 - 1e-6)))
    Ur, Vr = U[:, :r], V[:, :r]
    c = np.zeros(r, dtype=complex)
    c[0] = 1.0
    if st.k == 2 and r > 1:
        P = np.zeros(A.shape[0])
        P[st.slices[0]] = 1.0
        Q = (Ur.conj().T * P) @ Ur - (Vr.conj().T * P) @ Vr
        lam, E = np.linalg.eigh(Q)
        if lam[0] < 0 < lam[-1]:
            th = math.atan(math.sqrt(lam[-1] / -lam[0]))
            c = math.cos(th) * E[:, -1] + math.sin(th) * E[:, 0]
        else:
            c = E[:, int(np.argmin(np.abs(lam)))]
    u = Ur @ c
    v = Vr @ c
    delta = _delta_from(st, u, v)  # maps u-blocks onto v-directions (Delta u ~ v)
    return _certify(M, delta), (u, v)


# --------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------


def mu_bounds(M, block_sizes, *, d0=None, lower: str = "both", n_starts: int = 3,
              max_iter: int = 300, tol: float = 1e-13, seed: int = 0) -> MuBounds:
    """Upper and lower bounds of mu for a structure of full complex blocks.

    Parameters
    ----------
    M : array_like of complex, shape ``(n, n)``
        The matrix (e.g. an interconnection evaluated at one frequency).
    block_sizes : sequence of int
        Sizes of the square full complex blocks along the diagonal of ``Delta``,
        ``sum(block_sizes) == n``; e.g. ``(6, 6)``, ``(1, 1, 1)`` (complex scalars).
    d0 : array_like, shape ``(n_blocks,)``, optional
        Starting D-scales (e.g. those of a neighbouring frequency); the Osborne scales
        are tried as well.
    lower : {"both", "power", "subspace"}
        Lower-bound method: the perturbation built from the top singular subspace of
        the optimally scaled matrix, the power iteration, or both (the better wins).
    n_starts : int
        Random starts of the power iteration in addition to the singular-vector start.
    max_iter : int
        Maximum power iterations per start.
    tol : float
        Relative stagnation tolerance of the power iteration.
    seed : int
        Seed of the random starts (results are deterministic).

    Returns
    -------
    MuBounds
        ``upper``, ``lower``, ``d`` (shape ``(n_blocks,)``), ``delta`` (shape
        ``(n, n)`` or ``None``), ``block_sizes``.

    Raises
    ------
    InputError
        ``M`` not square, not finite, or block sizes that do not partition it.

    Examples
    --------
    >>> import numpy as np
    >>> M = np.array([[1.0, 2.0], [0.5, 1.0]])
    >>> r = mu_bounds(M, (1, 1))
    >>> round(r.upper, 9) == round(r.lower, 9)
    True
    """
    M, sizes = _check(M, block_sizes)
    if lower not in ("both", "power", "subspace"):
        raise InputError(f"unknown lower-bound method {lower!r} (both, power, subspace)")
    st = _Structure(sizes)
    if d0 is not None:
        d0 = np.asarray(d0, dtype=float)
        if d0.shape != (st.k,) or not np.all(np.isfinite(d0)) or np.any(d0 <= 0):
            raise InputError(f"d0 must be {st.k} positive finite scales")
    if not np.any(M):
        return MuBounds(0.0, 0.0, np.ones(st.k), None, sizes)

    upper, x_full = _upper_bound(M, st, d0)

    (rho, delta), (u, v) = _from_singular_subspace(M, st, x_full, upper)
    best = (rho, delta) if lower != "power" else (0.0, None)
    e = np.exp(x_full[st.blk])
    starts = [(v / e, v * e), (u / e, u * e)]
    rng = np.random.default_rng(seed)
    n = M.shape[0]
    for _ in range(max(0, int(n_starts))):
        starts.append((rng.standard_normal(n) + 1j * rng.standard_normal(n),
                       rng.standard_normal(n) + 1j * rng.standard_normal(n)))
    if lower == "subspace":
        starts = []
    for b0, w0 in starts:
        if best[0] >= upper * (1.0 - 1e-14):
            break
        cand = _power(M, st, b0, w0, int(max_iter), tol)
        if cand[0] > best[0]:
            best = cand
    lower, delta = best
    d = np.exp(x_full - x_full[0])
    return MuBounds(float(upper), float(lower), d, delta, sizes)


def mu_sweep(G_of_w, w, block_sizes, **kwargs) -> MuSweep:
    """Bounds of mu over a frequency sweep and the critical frequency.

    Parameters
    ----------
    G_of_w : callable or array_like
        ``G_of_w(w_k) -> (n, n)`` complex matrix for a frequency in rad/s, or an array
        of shape ``(nw, n, n)`` already evaluated at ``w``.
    w : array_like, shape ``(nw,)``
        Frequencies, rad/s.
    block_sizes : sequence of int
        Structure, see :func:`mu_bounds`.
    **kwargs
        Passed to :func:`mu_bounds` (``n_starts``, ``max_iter``, ``tol``, ``seed``).
        The D-scales of each frequency warm-start the next one.

    Returns
    -------
    MuSweep
        Bounds per frequency, the critical frequency ``w_crit`` (maximum of the lower
        bound), ``mu_crit``, the destabilising ``delta_crit`` there and the peak of the
        upper bound.

    Raises
    ------
    InputError
        Empty or non-finite ``w``, or a matrix of the wrong shape.
    """
    w = np.atleast_1d(np.asarray(w, dtype=float))
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)):
        raise InputError("w must be a non-empty 1-D array of finite frequencies")
    if callable(G_of_w):
        mats = None
    else:
        mats = np.asarray(G_of_w, dtype=complex)
        if mats.ndim != 3 or mats.shape[0] != w.size:
            raise InputError(f"G_of_w array must have shape (nw={w.size}, n, n), got {mats.shape}")
    kwargs.pop("d0", None)
    upper = np.empty(w.size)
    lower = np.empty(w.size)
    ds = []
    deltas = []
    d_prev = None
    for i, wk in enumerate(w):
        Mk = G_of_w(float(wk)) if mats is None else mats[i]
        r = mu_bounds(Mk, block_sizes, d0=d_prev, **kwargs)
        upper[i], lower[i] = r.upper, r.lower
        ds.append(r.d)
        deltas.append(r.delta)
        d_prev = r.d if np.all(np.isfinite(r.d)) else None
    i_c = int(np.argmax(lower))
    i_u = int(np.argmax(upper))
    return MuSweep(w=w, upper=upper, lower=lower, d=np.array(ds), w_crit=float(w[i_c]),
                   mu_crit=float(lower[i_c]), delta_crit=deltas[i_c],
                   upper_peak=float(upper[i_u]), w_upper_peak=float(w[i_u]))
