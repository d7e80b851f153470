"""Envelope coverage: does the certificate's premise hold where the vehicle flies?

The certificate of a cluster (beta >= 1) holds for model errors inside that cluster's
bounds.  Here fresh states drawn over the declared envelope (never used for training or
calibration) are put on clusters by the scheduler's own lookup, and for each one:

* its actual ``||Delta_m||`` and ``||Delta_a||`` against its top-1 cluster's nominal
  model, and whether both lie inside that cluster's bounds (``inside``);
* ``mu_actual``: the peak mu of the top-1 cluster's loop with the state's *actual*
  error sizes (closed form, refined peak, :func:`aerogs_cli.robust.peak_mu`);
* ``mu_blend``: the same for the law that actually flies, the blend of the k nearest
  clusters (its nominal ``M_b = sum w_i M_hat_i``, gains ``sum w_i Kp'_i``, ...), whose
  gains are no longer diagonal in any coordinates.  For the two full blocks the D-scaled
  bound ``min_d sqrt(1 + 1/d^2) sigma_max([gm A; d ga B])`` is exact; it is evaluated as
  an upper bound (any d bounds mu), first with ``gm sigma(A) + ga sigma(B)`` and, where
  that is not below 1, minimised over a grid of d, on a log grid of frequencies plus
  points around the blended loop's resonances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..design.bounds import member_uncertainty
from ..core.config import ModelConfig
from ..design.constants import ControllerDesign
from ..design.scheduler import ScheduleLookup
from ..execution import LocalExecutor
from ..design.formulations import formulation as _formulation
from ..airframe import bias_forces, gravity, mass_matrix
from ..robust import peak_mu
from ..design.sampling import EnvelopeStates, envelope_states

__all__ = ["state_dynamics", "state_uncertainty", "calibration_scores", "EnvelopeCoverage", "envelope_coverage", "blended_mu_upper"]


def state_dynamics(model: ModelConfig, states: EnvelopeStates, *, gravity_online: bool) -> tuple[np.ndarray, np.ndarray]:
    """True ``M`` (n, 6, 6) and bias ``N_b`` (n, 6) of each state, in the bias model
    (``N - G`` when gravity is computed online), N and N m."""
    M = mass_matrix(model, states.q, states.payload)
    N = bias_forces(model, states.q, states.qd, states.payload)
    if gravity_online:
        N = N - gravity(model, states.q, states.payload)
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
    return k, dm / gamma_m[k], da / gamma_a[k]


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


def blended_mu_upper(Kp, Kd, T, gm, ga, *, w_min=1e-2, w_max=1e4, n_grid=80, n_res=5, chunk=1000, executor=None,
                     n_jobs: int | None = None, progress=None):  # fmt: skip
    """Upper bound on mu of loops with full gain matrices, peak over a frequency grid.

    Parameters
    ----------
    Kp, Kd : ndarray, shape (n, 6, 6)
        Loop gains in the formulation's coordinates (1/s^2, 1/s).
    T : float
        Derivative filter time constant, s.
    gm, ga : ndarray, shape (n,)
        ``||Delta_m||`` and ``||Delta_a|| / e_tol``.
    chunk : int
        Loops per work item (each row's bound depends on that row only).
    executor : Executor, optional
        Runs the chunks (default: one after the other in this process).
    progress : callable, optional
        ``progress(task, done, total)`` over the chunks (task ``validate: blended mu``).

    Returns
    -------
    ndarray, shape (n,)
        ``max_w min_d sqrt(1 + 1/d^2) sigma_max([gm A; d ga B])`` over the grid, with
        ``A = (K - w^2 I)^-1 K``, ``B = (K - w^2 I)^-1``, ``K = Kp + j w Kd / (1 + j w T)``.
        Frequencies: a log grid on ``[w_min, w_max]`` plus ``n_res`` points around each
        ``sqrt(eig(Kp))``.
    """
    n = len(Kp)
    items = [(s, min(n, s + chunk)) for s in range(0, n, chunk)]
    shared = dict(Kp=Kp, Kd=Kd, T=T, gm=gm, ga=ga, w_min=w_min, w_max=w_max, n_grid=n_grid, n_res=n_res)
    parts = (executor or LocalExecutor()).map(_blended_chunk, items, shared=shared, n_jobs=n_jobs,
                                              task="validate: blended mu", progress=progress)  # fmt: skip
    return np.concatenate(parts) if parts else np.empty(0)


def _blended_chunk(rows, *, Kp, Kd, T, gm, ga, w_min, w_max, n_grid, n_res) -> np.ndarray:
    """:func:`blended_mu_upper` of the rows ``rows[0]:rows[1]`` (one work item)."""
    sl = slice(*rows)
    base = np.geomspace(w_min, w_max, n_grid)
    t_grid = np.geomspace(1e-4, 1e4, 33)
    kp, kd = Kp[sl], Kd[sl]
    lam = np.linalg.eigvals(kp).real.clip(min=1e-12)
    res = (np.sqrt(lam)[:, :, None] * np.linspace(0.7, 1.3, max(1, n_res))[None, None]).reshape(len(kp), -1)
    w = np.concatenate([np.broadcast_to(base, (len(kp), n_grid)), res], axis=1)  # (b, nw)
    jw = 1j * w
    K = kp[:, None] + (jw / (1.0 + jw * T))[:, :, None, None] * kd[:, None]  # (b, nw, 6, 6)
    Bm = np.linalg.inv(K - (w**2)[:, :, None, None] * np.eye(6))
    Am = np.eye(6) + (w**2)[:, :, None, None] * Bm
    sa = np.linalg.norm(Am, ord=2, axis=(2, 3))
    sb = np.linalg.norm(Bm, ord=2, axis=(2, 3))
    g_m, g_a = gm[sl][:, None], ga[sl][:, None]
    mu = g_m * sa + g_a * sb  # (b, nw), the d = sqrt(gm sa / ga sb) bound
    hard = np.argwhere(mu >= 1.0)
    if len(hard):
        bi, wi = hard[:, 0], hard[:, 1]
        P = g_m[bi, 0, None, None] ** 2 * np.einsum("nji,njk->nik", Am[bi, wi].conj(), Am[bi, wi])
        Q = g_a[bi, 0, None, None] ** 2 * np.einsum("nji,njk->nik", Bm[bi, wi].conj(), Bm[bi, wi])
        best = np.full(len(bi), np.inf)
        for t in t_grid:
            lam_max = np.linalg.eigvalsh(P + t * Q)[:, -1]
            best = np.minimum(best, np.sqrt((1.0 + 1.0 / t) * np.maximum(lam_max, 0.0)))
        mu[bi, wi] = np.minimum(mu[bi, wi], best)
    return mu.max(axis=1)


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


def envelope_coverage(model: ModelConfig, states: EnvelopeStates, lookup: ScheduleLookup, design: ControllerDesign,
                      M_hat_mean, N_hat_b, nominal_scale, gamma_m, gamma_a, Kp, Kd, *, T: float, e_tol: float,
                      grid: dict, progress=None, executor=None, n_jobs: int | None = None) -> EnvelopeCoverage:  # fmt: skip
    """Coverage of the test states (module docstring).

    Parameters
    ----------
    lookup : ScheduleLookup
        The scheduler's lookup with its ``k`` neighbours.
    design : ControllerDesign
        The law's constants (scaled nominal, q-space gains).
    M_hat_mean, N_hat_b, nominal_scale : the bound stage's nominal (member mean, scale).
    gamma_m, gamma_a : ndarray, shape (K,)
        The bounds the certificate uses.
    Kp, Kd : ndarray, shape (K, 6)
        Diagonal gains in the formulation's coordinates.
    grid : dict
        Frequency options of :func:`aerogs_cli.robust.peak_mu` (``w_min``, ``w_max``,
        ``n_grid``, ``n_res``, ``n_peaks``).
    executor : Executor, optional
        Runs the blended loops' bound in chunks (the costly part); the result does not
        depend on it.
    """
    nb = lookup.query(states.schedule)
    top = nb.clusters[:, 0]
    gravity_online = design.gravity_online
    M, N = state_dynamics(model, states, gravity_online=gravity_online)  # once, for both loops
    dm, da = state_uncertainty(model, states, top, M_hat_mean, N_hat_b, nominal_scale,
                               formulation=design.formulation, gravity_online=gravity_online, dynamics=(M, N))  # fmt: skip
    inside = (dm <= gamma_m[top]) & (da <= gamma_a[top])
    if progress is not None:
        progress("validate: envelope coverage", 1, 3)
    pk = peak_mu(Kp[top], Kd[top], T, dm, da / e_tol, **grid)
    if progress is not None:
        progress("validate: envelope coverage", 2, 3)
    Kpb, Kdb, dmb, dab = _blended_loop(design, nb.clusters, nb.weights, M, N)
    mub = blended_mu_upper(Kpb, Kdb, T, dmb, dab / e_tol, w_min=grid["w_min"], w_max=grid["w_max"],
                           n_grid=grid["n_grid"], n_res=max(1, grid["n_res"]), executor=executor, n_jobs=n_jobs,
                           progress=progress)  # fmt: skip
    if progress is not None:
        progress("validate: envelope coverage", 3, 3)
    return EnvelopeCoverage(states=states, clusters=nb.clusters, weights=nb.weights, delta_m=dm, delta_a=da,
                            inside=inside, mu_actual=pk.mu_peak, delta_m_blend=dmb, delta_a_blend=dab, mu_blend=mub)  # fmt: skip
