"""Local uncertainty of each cluster's nominal model (paper eqs. 12-15).

With a cluster's nominal model ``(M_hat, N_hat)`` in the inverse-dynamics law, a member
state's plant is ``x_ddot = (I + Delta_m) v + Delta_a``.  The formulations (what ``x``
is, and the norms of ``Delta_m`` and ``Delta_a`` in it) live in
:mod:`aerogs_cli.design.formulations`; every registered one is computed here (``normalized``,
``x = R q``, and ``paper``, ``x = q``, eqs. 13-14 literally).

Bias (``bias = "gravity"``): G is computed exactly online, so N and N_hat are replaced
by their velocity parts ``N - G`` and ``N_hat_velocity``.

Nominal (``nominal = "centered"``): ``M_hat`` is scaled by ``s = 2 / (l_lo + l_hi)``,
where ``l_lo`` is the ``(100 - p)``-th percentile of the members' smallest and ``l_hi`` the
``p``-th percentile of their largest eigenvalue of ``R M^-1 R`` (p = ``percentile``; 1 and
99 by default), so the spread is centred on 1.  ``nominal = "envelope"`` takes the same
percentiles (at the calibrated level) over the members *and* fresh envelope states that the scheduler's lookup puts
on the cluster (``centering``): the states between grid points, where the members' spread
says nothing, then count too (docs/certificate.md).

``gamma_m`` / ``gamma_a`` of a cluster are the ``p``-th percentiles over its members of
``||Delta_m||_2`` and ``||Delta_a||_2`` (linear interpolation, as ``numpy.percentile``).
With a velocity box (:class:`VelocityBox`), a member is a configuration and its
``||Delta_a||`` is the bound over every velocity of the box
(:mod:`aerogs_cli.design.velocity_box`).  These are the *training* bounds; the bound stage
then calibrates them on held-out states (:mod:`aerogs_cli.design.calibration`).
Everything is vectorised over samples (batched 6x6 linear algebra).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.config import ModelConfig
from .formulations import FORMULATIONS, MemberPieces, formulation, sqrtm_spd
from .formulations import formulation as _formulation
from .velocity_box import box_bound, velocity_coefficients

__all__ = [
    "VelocityBox",
    "group_percentile",
    "MemberUncertainty",
    "member_uncertainty",
    "centered_scale",
    "inertia_eigs",
    "envelope_scale",
    "gamma_m_only",
    "LocalBounds",
    "local_bounds",
]


def group_percentile(values: np.ndarray, labels: np.ndarray, k: int, q: float) -> np.ndarray:
    """Per-group percentile with linear interpolation (``numpy.percentile``'s default).

    Parameters
    ----------
    values : ndarray, shape (n,)
    labels : ndarray of int, shape (n,)
        Group of each value, in ``[0, k)``; every group non-empty.
    k : int
    q : float
        Percentile, 0-100.

    Returns
    -------
    ndarray, shape (k,)
    """
    # np.lexsort((values, labels)) in its two stable passes, the second over int16 labels
    # when they fit (radix sort): the same permutation, faster
    order = np.argsort(values, kind="stable")
    lab = labels[order]
    if k <= np.iinfo(np.int16).max:
        lab = lab.astype(np.int16)
    v = values[order[np.argsort(lab, kind="stable")]]
    counts = np.bincount(labels, minlength=k)
    start = np.r_[0, np.cumsum(counts)[:-1]]
    pos = (counts - 1) * (q / 100.0)
    lo = np.floor(pos).astype(int)
    hi = np.minimum(lo + 1, counts - 1)
    frac = pos - lo
    a, b = v[start + lo], v[start + hi]
    return a + (b - a) * frac


@dataclass(frozen=True)
class VelocityBox:
    """The training members are configurations; their additive error covers this box.

    Attributes
    ----------
    model : ModelConfig
    q : ndarray, shape (n, 6)
        The members' configurations.
    payload : ndarray, shape (n, 4)
    rates : tuple of 6 floats
        Half-widths of the velocity box, m/s and rad/s.
    chunk : int
        Members per batch of quadratic-form coefficients (memory: 1.7 kB each).
    """

    model: ModelConfig
    q: np.ndarray
    payload: np.ndarray
    rates: tuple[float, ...]
    chunk: int = 20000
    #: quadratic-form coefficients per chunk start, computed on first use (they depend on
    #: the members only, and every formulation and the global model bound the same box)
    _coefficients: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def coefficients(self, start: int) -> np.ndarray:
        """The velocity coefficients of the members of the chunk starting at ``start``."""
        if start not in self._coefficients:
            sl = slice(start, start + self.chunk)
            self._coefficients[start] = velocity_coefficients(self.model, self.q[sl], self.payload[sl])
        return self._coefficients[start]

    def bounds(self, A: np.ndarray, n_hat: np.ndarray, n_b: np.ndarray) -> np.ndarray:
        """``sup over the box ||A (n_hat - n_b(q_dot))||`` per member, shapes (n,6,6), (n,6), (n,6) -> (n,).

        ``n_b`` is the member's bias at the box centre (``N_center``, less G when gravity is
        online), so the residual at the centre is ``n_hat - n_b``.
        """
        out = np.empty(len(A))
        for s in range(0, len(A), self.chunk):
            sl = slice(s, s + self.chunk)
            out[sl] = box_bound(A[sl], n_hat[sl] - n_b[sl], self.coefficients(s), self.rates)
        return out


@dataclass(frozen=True)
class MemberUncertainty:
    """Per-sample uncertainty norms against the assigned cluster's nominal model.

    Attributes
    ----------
    dm, da : dict of str to ndarray, shape (n,)
        ``||Delta_m||_2`` (1) and ``||Delta_a||_2`` (the formulation's ``a_units``) by
        formulation name, every registered formulation.
    eig : ndarray, shape (n, 6)
        Eigenvalues of ``R M^-1 R`` with the *unscaled* member-mean nominal.
    """

    dm: dict[str, np.ndarray]
    da: dict[str, np.ndarray]
    eig: np.ndarray


def member_uncertainty(
    M: np.ndarray,
    N_b: np.ndarray,
    labels: np.ndarray,
    M_hat: np.ndarray,
    N_hat_b: np.ndarray,
    scale: np.ndarray | None = None,
    box: VelocityBox | None = None,
    names: tuple[str, ...] | None = None,
) -> MemberUncertainty:
    """Uncertainty of each state against its cluster's nominal model, every formulation
    (or only those of ``names``).

    Parameters
    ----------
    M : ndarray, shape (n, 6, 6)
        True inertia matrices.
    N_b : ndarray, shape (n, 6)
        True bias forces in the chosen bias model (``N`` or ``N - G``).
    labels : ndarray of int, shape (n,)
        Assigned cluster of each state.
    M_hat : ndarray, shape (K, 6, 6)
        Member-mean nominal inertia (unscaled).
    N_hat_b : ndarray, shape (K, 6)
        Nominal bias (``N_hat`` or ``N_hat_velocity``).
    scale : ndarray, shape (K,), optional
        Nominal scale ``s`` (1 when omitted).
    box : VelocityBox, optional
        The additive norms are bounds over this velocity box (``N_b`` at its centre).
    names : tuple of str, optional
        Formulations to compute (default: every registered one).
    """
    return _Pieces(M, N_b, labels, M_hat, N_hat_b, box=box, names=names).norms(scale)


def inertia_eigs(Minv: np.ndarray, labels: np.ndarray, M_hat: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
    """``eig(R M^-1 R)`` (ascending, (n, 6)) of each state against its cluster, ``R = M_hat^(1/2)``
    (or the states' ``R`` given, (n, 6, 6)): the nominal scale ``s`` moves them to ``s eig``."""
    R = sqrtm_spd(M_hat)[labels] if R is None else R
    X = R @ Minv @ R
    return np.linalg.eigvalsh(0.5 * (X + np.swapaxes(X, 1, 2)))


def _member_pieces(Minv: np.ndarray, labels: np.ndarray, M_hat: np.ndarray) -> MemberPieces:
    """``R = M_hat^(1/2)`` of each member's cluster and ``eig(R M^-1 R)``, the parts of the
    multiplicative error that do not depend on the nominal scale."""
    R = sqrtm_spd(M_hat)[labels]
    return MemberPieces(Minv, M_hat[labels], R, inertia_eigs(Minv, labels, M_hat, R))


class _Pieces:
    """The scale-independent parts, computed once: ``M^-1``, ``R``, ``eig(R M^-1 R)``, and
    each formulation's additive norm at unit scale."""

    def __init__(self, M, N_b, labels, M_hat, N_hat_b, Minv=None, box: VelocityBox | None = None, names=None):
        self.labels, self.M_hat = labels, M_hat
        self.forms = {n: FORMULATIONS[n] for n in (FORMULATIONS if names is None else names)}
        Minv = np.linalg.inv(M) if Minv is None else Minv
        self.members = _member_pieces(Minv, labels, M_hat)
        self.eig = eig = self.members.eig
        R = self.members.R
        self.a: dict[str, np.ndarray] = {}
        if box is None:
            Minv_r = np.einsum("nij,nj->ni", Minv, N_hat_b[labels] - N_b)
            for name, f in self.forms.items():
                self.a[name] = np.linalg.norm(f.additive_error(Minv_r, R), axis=1)
        else:
            for name, f in self.forms.items():
                self.a[name] = box.bounds(f.additive_map(Minv, R), N_hat_b[labels], N_b)

    def dm(self, scale: np.ndarray, name: str) -> np.ndarray:
        return formulation(name).delta_m_norm(self.members, scale[self.labels])

    def norms(self, scale: np.ndarray | None) -> MemberUncertainty:
        s = np.ones(len(self.M_hat)) if scale is None else np.asarray(scale, float)
        si = s[self.labels]
        dm = {name: f.delta_m_norm(self.members, si) for name, f in self.forms.items()}
        da = {name: f.additive_scale(si) * self.a[name] for name, f in self.forms.items()}
        return MemberUncertainty(dm, da, self.eig)


def gamma_m_only(
    M: np.ndarray,
    Minv: np.ndarray,
    labels: np.ndarray,
    M_hat: np.ndarray,
    *,
    formulation: str,
    percentile: float,
    nominal: str,
) -> np.ndarray:
    """gamma_m per cluster in one formulation only (the elbow sweep's certifiable K).

    ``Minv`` is ``inv(M)``, passed in so that a sweep over K computes it once.
    """
    K = len(M_hat)
    members = _member_pieces(Minv, labels, M_hat)  # no additive error: gamma_m only
    # the sweep has no lookup yet: "envelope" centres on the members, as "centered" does
    scale = centered_scale(members.eig, labels, K, percentile) if nominal in ("centered", "envelope") else np.ones(K)
    dm = _formulation(formulation).delta_m_norm(members, scale[labels])
    return group_percentile(dm, labels, K, percentile)


def centered_scale(eig: np.ndarray, labels: np.ndarray, k: int, percentile: float) -> np.ndarray:
    """Nominal scale ``2 / (l_lo + l_hi)`` per cluster, shape (k,)."""
    l_lo = group_percentile(eig[:, 0], labels, k, 100.0 - percentile)
    l_hi = group_percentile(eig[:, -1], labels, k, percentile)
    return 2.0 / (l_lo + l_hi)


def envelope_scale(eig: np.ndarray, labels: np.ndarray, clusters: np.ndarray, state_eig: np.ndarray, k: int,
                   percentile: float) -> np.ndarray:  # fmt: skip
    """Nominal scale ``2 / (l_lo + l_hi)`` of ``nominal = "envelope"`` per cluster, shape (k,).

    ``l_lo`` is the smaller of the members' smallest eigenvalue of ``R M^-1 R`` (``eig``,
    (n, 6) or its two ends (n, 2)) and the ``(100 - percentile)``-th percentile over the
    members and the fresh states (``state_eig``, (c, 2), on ``clusters``); ``l_hi`` the
    larger of the members' largest and the ``percentile``-th one.  Every member stays
    inside the centred spread (the grid's corners, which fresh states rarely reach), and
    the states' tail sets the centre.
    """
    ends = np.asarray(eig, float)[:, [0, -1]]
    both = np.concatenate([ends, np.asarray(state_eig, float).reshape(-1, 2)])
    lab = np.r_[labels, np.asarray(clusters, dtype=np.int64)]
    l_lo = np.minimum(group_percentile(ends[:, 0], labels, k, 0.0), group_percentile(both[:, 0], lab, k, 100.0 - percentile))
    l_hi = np.maximum(group_percentile(ends[:, 1], labels, k, 100.0), group_percentile(both[:, 1], lab, k, percentile))
    return 2.0 / (l_lo + l_hi)


@dataclass(frozen=True)
class LocalBounds:
    """Per-cluster bounds, every registered formulation.

    Attributes
    ----------
    nominal_scale : ndarray, shape (K,)
    gamma_m, gamma_a : dict of str to ndarray, shape (K,)
        Training percentiles of ``||Delta_m||`` and ``||Delta_a||`` by formulation name.
    members : MemberUncertainty
        The per-sample norms the percentiles were taken over (with the scale applied).
    """

    nominal_scale: np.ndarray
    gamma_m: dict[str, np.ndarray]
    gamma_a: dict[str, np.ndarray]
    members: MemberUncertainty

    def gamma(self, formulation: str) -> tuple[np.ndarray, np.ndarray]:
        """``(gamma_m, gamma_a)`` of one formulation, each shape (K,)."""
        return self.gamma_m[formulation], self.gamma_a[formulation]


def local_bounds(
    M: np.ndarray,
    N_b: np.ndarray,
    labels: np.ndarray,
    M_hat: np.ndarray,
    N_hat_b: np.ndarray,
    *,
    percentile: float,
    nominal: str,
    box: VelocityBox | None = None,
    centering: tuple[np.ndarray, np.ndarray] | None = None,
    centering_percentile: float | None = None,
) -> LocalBounds:
    """gamma_m and gamma_a per cluster in every registered formulation (see module docstring).

    With ``box``, each member's additive norm is its bound over the velocity box and
    ``N_b`` holds the members' biases at the box centre.  ``nominal = "envelope"`` needs
    ``centering = (clusters (c,), eig (c, 2))``: the lookup's cluster and the smallest and
    largest ``eig(R M^-1 R)`` of fresh envelope states, centred on with the members at
    ``centering_percentile`` (default ``percentile``; the bound stage uses the calibrated
    level ``100 (1 - alpha / 2)``, the tail that calibration then measures).
    """
    K = len(M_hat)
    pieces = _Pieces(M, N_b, labels, M_hat, N_hat_b, box=box)
    if nominal == "centered":
        scale = centered_scale(pieces.eig, labels, K, percentile)
    elif nominal == "envelope":
        if centering is None:
            raise ValueError("nominal 'envelope' needs the centering states' eigenvalues")
        pc = percentile if centering_percentile is None else centering_percentile
        scale = envelope_scale(pieces.eig, labels, *centering, K, pc)
    elif nominal == "mean":
        scale = np.ones(K)
    else:
        raise ValueError(f"unknown nominal {nominal!r}")
    mem = pieces.norms(scale)
    return LocalBounds(
        nominal_scale=scale,
        gamma_m={name: group_percentile(v, labels, K, percentile) for name, v in mem.dm.items()},
        gamma_a={name: group_percentile(v, labels, K, percentile) for name, v in mem.da.items()},
        members=mem,
    )
