"""Envelope coverage: does the certificate's premise hold where the vehicle flies?

The certificate of a cluster (beta >= 1) holds for model errors inside that cluster's
bounds.  Here fresh states drawn over the declared envelope (never used for training or
calibration) are put on clusters by the scheduler's own lookup, and for each one:

* its actual ``||Delta_m||`` and ``||Delta_a||`` against its top-1 cluster's nominal
  model, and whether both lie inside that cluster's bounds (``inside``);
* ``mu_actual``: an upper bound of the peak mu over all frequencies of the top-1
  cluster's loop with the state's *actual* error sizes (closed form with interval bounds
  between grid points, :func:`aerogs_cli.robust.certified.certified_peak_mu`, within 2 %);
* ``mu_blend``: the same for the law that actually flies, the blend of the k nearest
  clusters with the certified cap on the others' weight (its nominal ``M_b = sum w_i M_hat_i``, gains ``sum w_i Kp'_i``, ...), whose
  gains are no longer diagonal in any coordinates.  For the two full blocks the D-scaled
  bound ``min_d sqrt(1 + 1/d^2) sigma_max([gm A; d ga B])`` is exact; it is evaluated as
  an upper bound (any d bounds mu), first with ``gm sigma(A) + ga sigma(B)`` and, where
  that is not below 1, minimised over a grid of d, on a log grid of frequencies plus
  points around the blended loop's resonances, and between those points by a
  perturbation bound (:func:`aerogs_cli.robust.certified.interval_bound_full`), bisected
  until it is below 1 (``blend_rtol``: or within that of the evaluated values): an upper
  bound over all frequencies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..design.bounds import inertia_eigs, member_uncertainty
from ..core.config import ModelConfig
from ..design.constants import ControllerDesign
from ..design.scheduler import ScheduleLookup
from ..execution import LocalExecutor
from ..design.formulations import formulation as _formulation
from ..airframe import as_airframe
from ..robust.certified import certified_peak_mu
from ..robust.frequency import FrequencyGrid
from ..design.sampling import EnvelopeStates, envelope_states

if TYPE_CHECKING:
    from ..design.folder import Design

__all__ = ["state_dynamics", "state_uncertainty", "calibration_scores", "CENTERING_STREAM", "centering_eigs", "centering_states", "bound_ratio", "EnvelopeCoverage", "envelope_coverage", "blended_mu_upper",
           "FlownBounds", "flown_bounds", "flown_inside", "longest_run"]


def state_dynamics(model: ModelConfig, states: EnvelopeStates, *, gravity_online: bool) -> tuple[np.ndarray, np.ndarray]:
    """True ``M`` (n, 6, 6) and bias ``N_b`` (n, 6) of each state, in the bias model
    (``N - G`` when gravity is computed online), N and N m."""
    M, N, G = as_airframe(model).dynamics(states.q, states.qd, states.payload)
    if gravity_online:
        N = N - G
        # at rest the velocity terms vanish exactly (not to the rounding of N - G): a
        # zero-rate envelope has no additive residual at all, as its training bound says
        N[~np.any(states.qd != 0, axis=1)] = 0.0
    return M, N


def state_uncertainty(model: ModelConfig, states: EnvelopeStates, clusters, M_hat, N_hat_b, nominal_scale, *,
                      formulation: str, gravity_online: bool, dynamics=None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Actual ``(||Delta_m||, ||Delta_a||)`` of each state against a cluster, driving formulation.

    Parameters
    ----------
    states : EnvelopeStates
        n states (true M and N at each).
    dynamics : (M, N_b), optional
        :func:`state_dynamics` of ``states``, when the caller has it already.
    clusters : ndarray of int, shape (n,)
    M_hat : ndarray, shape (K, 6, 6)
        Member-mean nominal inertia (unscaled).
    N_hat_b : ndarray, shape (K, 6)
        Nominal bias in the bias model (``N_hat_velocity`` when gravity is online).
    nominal_scale : ndarray, shape (K,)

    Returns
    -------
    dm, da : ndarray, shape (n,)
    """
    M, N = state_dynamics(model, states, gravity_online=gravity_online) if dynamics is None else dynamics
    labels = np.asarray(clusters, dtype=np.int64)
    mem = member_uncertainty(M, N, labels, M_hat, N_hat_b, nominal_scale, names=(formulation,))
    return mem.dm[formulation], mem.da[formulation]


def calibration_scores(i: int, *, model: ModelConfig, envelope, batch: int, seed: int, lookup: ScheduleLookup | None,
                       M_hat, N_hat_b, nominal_scale, gamma_m, gamma_a, formulation: str,
                       gravity_online: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Scores of calibration batch ``i`` (a work item of :func:`aerogs_cli.design.calibration.calibrate`).

    The batch's ``batch`` states are drawn from ``envelope`` with seed ``(seed, i)``, put
    on clusters by ``lookup`` (top-1; ``None``: one global model, cluster 0) and scored
    against the clusters' training bounds.

    Returns
    -------
    clusters : ndarray of int, shape (batch,)
    s_m, s_a : ndarray, shape (batch,)
        ``||Delta_m|| / gamma_m[k]`` and ``||Delta_a|| / gamma_a[k]``.
    """
    st = envelope_states(envelope, batch, (seed, i))
    k = np.zeros(len(st), dtype=np.int64) if lookup is None else lookup.nearest(st.schedule)
    dm, da = state_uncertainty(model, st, k, M_hat, N_hat_b, nominal_scale, formulation=formulation,
                               gravity_online=gravity_online)  # fmt: skip
    return k, bound_ratio(dm, gamma_m[k]), bound_ratio(da, gamma_a[k])


#: Third seed word of the centering states, ``(calibration_seed, batch, CENTERING_STREAM)``:
#: a stream of its own, disjoint from the calibration batches ``(calibration_seed, batch)``.
CENTERING_STREAM = 1


def centering_eigs(i: int, *, model: ModelConfig, envelope, batch: int, seed: int,
                   nominals: tuple[tuple[ScheduleLookup | None, np.ndarray], ...]) -> list[tuple[np.ndarray, np.ndarray]]:  # fmt: skip
    """Centering batch ``i`` (a work item of :func:`centering_states`): ``batch`` envelope
    states seeded by ``(seed, i, CENTERING_STREAM)``, scored against each ``(lookup, M_hat)``
    of ``nominals`` (the states put on clusters by ``lookup``, top-1; ``None``: one global
    model, cluster 0).

    Returns
    -------
    list, one ``(clusters, eig)`` per nominal
        ``clusters`` (batch,) int; ``eig`` (batch, 2), the smallest and largest eigenvalue
        of ``R M^-1 R`` with ``R = M_hat^(1/2)`` of the state's cluster.
    """
    st = envelope_states(envelope, batch, (seed, i, CENTERING_STREAM))
    M, _, _ = as_airframe(model).dynamics(st.q, st.qd, st.payload)
    Minv = np.linalg.inv(M)
    out = []
    for lookup, M_hat in nominals:
        k = np.zeros(len(st), dtype=np.int64) if lookup is None else lookup.nearest(st.schedule)
        out.append((k, inertia_eigs(Minv, k, np.asarray(M_hat, float))[:, [0, -1]]))
    return out


def centering_states(n_states: int, *, batch: int, executor=None, n_jobs: int | None = None,
                     **shared) -> list[tuple[np.ndarray, np.ndarray]]:  # fmt: skip
    """``n_states`` centering states (rounded up to whole batches) for ``nominal = "envelope"``
    (:func:`aerogs_cli.design.bounds.local_bounds`): one ``(clusters, eig)`` per nominal of
    :func:`centering_eigs`, its batches in batch order (the same for any executor)."""
    ids = list(range(max(1, -(-int(n_states) // int(batch)))))
    kw = dict(shared, batch=batch)
    if executor is None:
        parts = [centering_eigs(i, **kw) for i in ids]
    else:
        parts = executor.map(centering_eigs, ids, shared=kw, n_jobs=n_jobs, task="bound: centering states")
    return [(np.concatenate([p[m][0] for p in parts]), np.concatenate([p[m][1] for p in parts]))
            for m in range(len(parts[0]))]  # fmt: skip


def bound_ratio(value: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """``value / bound``, with a zero bound read as a bound: ``0 / 0 = 0`` (the value equals
    its bound, inside), ``x / 0 = inf`` for ``x > 0`` (outside).

    A zero bound is what a zero-width envelope gives (no velocities: no velocity residual,
    ``||Delta_a|| = gamma_a = 0``); a plain division made those states ``nan``, never inside.
    """
    value = np.asarray(value, float)
    bound = np.asarray(bound, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = value / bound
    zero = bound == 0
    return np.where(zero, np.where(value > 0, np.inf, 0.0), r)


def _blended_loop(design: ControllerDesign, clusters, weights, M, N_b):
    """Blended nominal, loop gains in the formulation's coordinates and actual errors."""
    w = np.asarray(weights, float)
    Mb = np.einsum("nk,nkij->nij", w, design.M_hat[clusters])
    Kpb = np.einsum("nk,nkij->nij", w, design.Kp_q[clusters])
    Kdb = np.einsum("nk,nkij->nij", w, design.Kd_q[clusters])
    Nb = np.einsum("nk,nki->ni", w, design.N_hat[clusters])
    Minv = np.linalg.inv(M)
    Kp, Kd, Dm, A = _formulation(design.formulation).blended_loop(Mb, Kpb, Kdb, Minv)
    da = np.linalg.norm(np.einsum("nij,nj->ni", A, Nb - N_b), axis=1)
    dm = np.linalg.norm(Dm, ord=2, axis=(1, 2))
    return Kp, Kd, dm, da


def blended_mu_upper(Kp, Kd, T, gm, ga, grid: FrequencyGrid, *, chunk=1000, executor=None,
                     n_jobs: int | None = None, progress=None, rtol: float = 0.05, max_rounds: int = 16):  # fmt: skip
    """Upper bound on ``sup_w mu`` over *all* frequencies of loops with full gain matrices.

    Parameters
    ----------
    Kp, Kd : ndarray, shape (n, 6, 6)
        Loop gains in the formulation's coordinates (1/s^2, 1/s).
    T : float
        Derivative filter time constant, s.
    gm, ga : ndarray, shape (n,)
        ``||Delta_m||`` and ``||Delta_a|| / e_tol``.
    grid : FrequencyGrid
        The starting frequencies: its log grid plus ``max(1, n_res)`` points around each
        ``sqrt(eig(Kp))`` (``n_peaks`` is not used).
    chunk : int
        Loops per work item (each row's bound depends on that row only).
    executor : Executor, optional
        Runs the chunks (default: one after the other in this process).
    progress : callable, optional
        ``progress(task, done, total)`` over the chunks (task ``validate: blended mu``).
    rtol, max_rounds : float, int
        An interval is bisected (at most ``max_rounds`` times) while its bound is ``>= 1``
        (not yet proven) or above ``1 + rtol`` times the largest value attained.

    Returns
    -------
    ndarray, shape (n,)
        At the evaluated frequencies the D-scaled bound
        ``min_d sqrt(1 + 1/d^2) sigma_max([gm A; d ga B])`` (``>=`` mu), with
        ``A = (K - w^2 I)^-1 K``, ``B = (K - w^2 I)^-1``, ``K = Kp + j w Kd / (1 + j w T)``,
        and between them the perturbation bound of
        :func:`aerogs_cli.robust.certified.interval_bound_full` (module docstring there):
        the largest interval bound over ``[0, inf)``, starting from ``grid``.
    """
    n = len(Kp)
    items = [(s, min(n, s + chunk)) for s in range(0, n, chunk)]
    shared = dict(Kp=Kp, Kd=Kd, T=T, gm=gm, ga=ga, grid=grid, rtol=rtol, max_rounds=max_rounds)
    parts = (executor or LocalExecutor()).map(_blended_chunk, items, shared=shared, n_jobs=n_jobs,
                                              task="validate: blended mu", progress=progress)  # fmt: skip
    return np.concatenate(parts) if parts else np.empty(0)


_T_GRID = np.geomspace(1e-4, 1e4, 33)


def _blended_points(kp, kd, T, w, g_m, g_a):
    """At frequencies ``w`` (m,) of loops ``kp``, ``kd`` (m, 6, 6): the point bound, ``||B||``
    and the two interval pieces (separate norms; the best D-scale and its sigma)."""
    jw = 1j * w
    K = kp + (jw / (1.0 + jw * T))[:, None, None] * kd
    Bm = np.linalg.inv(K - (w**2)[:, None, None] * np.eye(kp.shape[-1]))
    Am = np.eye(kp.shape[-1]) + (w**2)[:, None, None] * Bm
    sa = np.linalg.norm(Am, ord=2, axis=(1, 2))
    sb = np.linalg.norm(Bm, ord=2, axis=(1, 2))
    mu = g_m * sa + g_a * sb  # the d = sqrt(gm sa / ga sb) bound
    t_best = np.full(len(w), np.nan)
    sig_best = np.full(len(w), np.nan)
    hard = np.flatnonzero(mu >= 1.0)
    if len(hard):
        P = g_m[hard, None, None] ** 2 * np.einsum("nji,njk->nik", Am[hard].conj(), Am[hard])
        Q = g_a[hard, None, None] ** 2 * np.einsum("nji,njk->nik", Bm[hard].conj(), Bm[hard])
        best = np.full(len(hard), np.inf)
        tb = np.full(len(hard), np.nan)
        sg = np.full(len(hard), np.nan)
        for t in _T_GRID:
            lam_max = np.maximum(np.linalg.eigvalsh(P + t * Q)[:, -1], 0.0)
            val = np.sqrt((1.0 + 1.0 / t) * lam_max)
            better = val < best
            best = np.where(better, val, best)
            tb = np.where(better, t, tb)
            sg = np.where(better, np.sqrt(lam_max), sg)
        mu[hard] = np.minimum(mu[hard], best)
        t_best[hard], sig_best[hard] = tb, sg
    return mu, sa, sb, t_best, sig_best


def _interval(kdn, w0, w1, at, g_m, g_a):
    """Bound over ``[w0, w1]`` from the point data ``at`` of one end (``w0`` or ``w1``)."""
    from ..robust.certified import interval_bound_full

    wa = at["w"]
    e = kdn * (w1 - w0) + (w1 * w1 - w0 * w0)
    b0 = at["sb"]
    q = b0 * e
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        bw = np.where(q < 1.0, b0 / (1.0 - q), np.inf)
        dB = np.where(q < 1.0, b0 * q / (1.0 - q), np.inf)
        dA = (w1 * w1 - w0 * w0) * bw + wa * wa * dB
        sep = g_m * (at["sa"] + dA) + g_a * (at["sb"] + dB)
    t = at["t"]
    d = np.sqrt(np.where(np.isnan(t), 1.0, t))
    joint = interval_bound_full(kdn, w0, w1, np.where(np.isnan(t), np.inf, at["sig"]), b0, g_m, g_a, d, w_ref=wa)
    return np.where(q < 1.0, np.minimum(sep, joint), np.inf)


def _blended_chunk(rows, *, Kp, Kd, T, gm, ga, grid: FrequencyGrid, rtol=0.05, max_rounds=16) -> np.ndarray:
    """:func:`blended_mu_upper` of the rows ``rows[0]:rows[1]`` (one work item)."""
    sl = slice(*rows)
    kp, kd = Kp[sl], Kd[sl]
    b = len(kp)
    g_m, g_a = np.asarray(gm, float)[sl], np.asarray(ga, float)[sl]
    base = grid.points()
    lam = np.linalg.eigvals(kp).real.clip(min=1e-12)
    res = (np.sqrt(lam)[:, :, None] * np.linspace(0.7, 1.3, max(1, grid.n_res))[None, None]).reshape(b, -1)
    w = np.sort(np.concatenate([np.broadcast_to(base, (b, len(base))), res], axis=1), axis=1)  # (b, nw)
    nw = w.shape[1]
    r = np.repeat(np.arange(b), nw)
    wf = w.reshape(-1)
    mu, sa, sb, tb, sg = _blended_points(kp[r], kd[r], T, wf, g_m[r], g_a[r])
    attained = mu.reshape(b, nw).max(axis=1)
    kdn_all = np.linalg.norm(kd, ord=2, axis=(1, 2))
    # intervals between consecutive points of a row, each with the data of both ends
    pt = dict(w=wf, mu=mu, sa=sa, sb=sb, t=tb, sig=sg)
    left = {k: v.reshape(b, nw)[:, :-1].reshape(-1) for k, v in pt.items()}
    right = {k: v.reshape(b, nw)[:, 1:].reshape(-1) for k, v in pt.items()}
    ri = np.repeat(np.arange(b), nw - 1)
    upper = attained.copy()
    # [0, w_first]: |A| <= 1 + w^2 |B|, |B(w)| from the perturbation of B(w_first) (w0 = 0)
    first = {k: v.reshape(b, nw)[:, 0] for k, v in pt.items()}
    u0 = _interval(kdn_all, np.zeros(b), first["w"], first, g_m, g_a)
    # [w_last, inf): |B| <= 1 / (w^2 - ||K||) once w^2 > sup ||K||, |A| = |B K|
    kmax = np.linalg.norm(kp, ord=2, axis=(1, 2)) + kdn_all * (1.0 / T if T > 0 else np.inf)
    wl = w[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        tail_b = np.where(wl * wl > kmax, 1.0 / (wl * wl - kmax), np.inf)
    tail = g_m * kmax * tail_b + g_a * tail_b
    upper = np.maximum(upper, np.maximum(u0, tail))
    for round_ in range(max_rounds + 1):
        kdn = kdn_all[ri]
        u = np.minimum(_interval(kdn, left["w"], right["w"], left, g_m[ri], g_a[ri]),
                       _interval(kdn, left["w"], right["w"], right, g_m[ri], g_a[ri]))  # fmt: skip
        # open: not yet proven below 1 (unless the row attains 1 already), or loose
        open_ = ((u >= 1.0) & (attained[ri] < 1.0)) | (u > attained[ri] * (1.0 + rtol))
        if round_ == max_rounds:
            open_[:] = False
        np.maximum.at(upper, ri[~open_], u[~open_])
        if not open_.any():
            break
        L = {k: v[open_] for k, v in left.items()}
        R = {k: v[open_] for k, v in right.items()}
        ri = ri[open_]
        mid = np.sqrt(L["w"] * R["w"])
        m_mu, m_sa, m_sb, m_t, m_sg = _blended_points(kp[ri], kd[ri], T, mid, g_m[ri], g_a[ri])
        np.maximum.at(attained, ri, m_mu)
        M = dict(w=mid, mu=m_mu, sa=m_sa, sb=m_sb, t=m_t, sig=m_sg)
        left = {k: np.r_[L[k], M[k]] for k in L}
        right = {k: np.r_[M[k], R[k]] for k in R}
        ri = np.r_[ri, ri]
    return np.maximum(upper, attained)


@dataclass(frozen=True)
class EnvelopeCoverage:
    """Envelope coverage of n fresh test states (k blended clusters).

    Attributes
    ----------
    states : EnvelopeStates
    clusters, weights : ndarray, shape (n, k)
        The scheduler's clusters (nearest first) and blend weights.
    delta_m, delta_a : ndarray, shape (n,)
        Actual errors against the top-1 cluster (driving formulation).
    inside : ndarray of bool, shape (n,)
        Both inside the top-1 cluster's (calibrated) bounds.
    mu_actual : ndarray, shape (n,)
        Peak mu of the top-1 loop at the actual error sizes.
    delta_m_blend, delta_a_blend : ndarray, shape (n,)
        Actual errors of the blended nominal.
    mu_blend : ndarray, shape (n,)
        Upper bound on the peak mu of the blended loop at its actual error sizes.
    """

    states: EnvelopeStates
    clusters: np.ndarray
    weights: np.ndarray
    delta_m: np.ndarray
    delta_a: np.ndarray
    inside: np.ndarray
    mu_actual: np.ndarray
    delta_m_blend: np.ndarray
    delta_a_blend: np.ndarray
    mu_blend: np.ndarray

    @property
    def coverage_inside(self) -> float:
        return float(self.inside.mean())

    @property
    def coverage_mu(self) -> float:
        return float((self.mu_actual < 1.0).mean())

    @property
    def coverage_mu_blend(self) -> float:
        return float((self.mu_blend < 1.0).mean())


def envelope_coverage(design: "Design", lookup: ScheduleLookup, states: EnvelopeStates, grid: FrequencyGrid, *,
                      progress=None, executor=None, n_jobs: int | None = None,
                      blend_rtol: float = np.inf) -> EnvelopeCoverage:  # fmt: skip
    """Coverage of the test states (module docstring).

    Parameters
    ----------
    design : Design
        The design, passed whole: its airframe, its law's constants (``law``: scaled
        nominal, q-space gains), its nominal (``M_hat_mean``, ``N_hat_b``,
        ``nominal_scale``), the bounds the certificate uses (``gamma_m``, ``gamma_a``),
        the gains in the formulation's coordinates (``Kp``, ``Kd``), ``T`` and ``e_tol``.
    lookup : ScheduleLookup
        The scheduler's lookup with its ``k`` neighbours (the flight-time one).
    states : EnvelopeStates
        The fresh test states.
    grid : FrequencyGrid
        Tune's search grid (the certified peak and the blended loops' bound start there).
    executor : Executor, optional
        Runs the blended loops' bound in chunks (the costly part); the result does not
        depend on it.
    blend_rtol : float
        Bisection tolerance of the blended bound (:func:`blended_mu_upper`).  The default
        ``inf`` only proves ``mu < 1`` (the bound is then an upper bound, not a tight one):
        the blend is certified over every weight vector by ``tune`` (gains.h5
        ``blend_cap``), so this per-state bound is a cross-check, and a tight one costs
        about twice as much.
    """
    nb = lookup.query(states.schedule)
    top = nb.clusters[:, 0]
    law, go, T, e_tol = design.law, design.gravity_online, design.T, design.e_tol
    M, N = state_dynamics(design.airframe, states, gravity_online=go)  # once, for both loops
    dm, da = state_uncertainty(design.airframe, states, top, design.M_hat_mean, design.N_hat_b, design.nominal_scale,
                               formulation=law.formulation, gravity_online=go, dynamics=(M, N))  # fmt: skip
    inside = (dm <= design.gamma_m[top]) & (da <= design.gamma_a[top])
    if progress is not None:
        progress("validate: envelope coverage", 1, 3)
    pk = certified_peak_mu(design.Kp[top], design.Kd[top], T, dm, da / e_tol, rtol=0.02, **grid.options())
    if progress is not None:
        progress("validate: envelope coverage", 2, 3)
    weights = law.blend_weights(nb.clusters, nb.weights)  # what the law blends (certified cap)
    Kpb, Kdb, dmb, dab = _blended_loop(law, nb.clusters, weights, M, N)
    mub = blended_mu_upper(Kpb, Kdb, T, dmb, dab / e_tol, grid, executor=executor, n_jobs=n_jobs, progress=progress,
                           rtol=blend_rtol)  # fmt: skip
    if progress is not None:
        progress("validate: envelope coverage", 3, 3)
    return EnvelopeCoverage(states=states, clusters=nb.clusters, weights=weights, delta_m=dm, delta_a=da,
                            inside=inside, mu_actual=pk.upper, delta_m_blend=dmb, delta_a_blend=dab, mu_blend=mub)  # fmt: skip


@dataclass(frozen=True)
class FlownBounds:
    """What the certificate of the cluster the law used at a step covers: its nominal model
    and calibrated bounds (arrays of shape (K, ...), the bound stage's own)."""

    model: object  # an Airframe (or a ModelConfig: the paper's)
    M_hat: np.ndarray
    N_hat_b: np.ndarray
    nominal_scale: np.ndarray
    gamma_m: np.ndarray
    gamma_a: np.ndarray
    formulation: str
    gravity_online: bool


def flown_bounds(design: "Design") -> FlownBounds:
    """:class:`FlownBounds` of a design: its clusters' member-mean nominal, nominal scale
    and calibrated bounds."""
    return FlownBounds(design.airframe, design.M_hat_mean, design.N_hat_b, design.nominal_scale, design.gamma_m,
                       design.gamma_a, design.formulation, design.gravity_online)  # fmt: skip


def flown_inside(bounds: FlownBounds, q: np.ndarray, qd: np.ndarray, payload: np.ndarray, clusters: np.ndarray) -> np.ndarray:
    """Per flown step: is the true model error inside *both* calibrated bounds of the cluster
    the law used (``clusters``, the top-1 of each step)?  ``q``, ``qd`` (k, n), ``payload``
    (n, 4): the true state and payload."""
    schedule = np.concatenate([q[:, 4:], qd, payload], axis=1)
    st = EnvelopeStates(schedule=schedule, q=q, qd=qd, payload=payload)
    k = np.asarray(clusters, dtype=np.int64)
    dm, da = state_uncertainty(bounds.model, st, k, bounds.M_hat, bounds.N_hat_b, bounds.nominal_scale,
                               formulation=bounds.formulation, gravity_online=bounds.gravity_online)  # fmt: skip
    return (dm <= bounds.gamma_m[k]) & (da <= bounds.gamma_a[k])


def longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of consecutive ``True`` in a 1-D mask (0 if none)."""
    m = np.r_[False, np.asarray(mask, bool), False].astype(np.int8)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return int((ends - starts).max()) if len(starts) else 0
