"""Independent checks of a finished design (``validate`` stage).

1. **Dense beta.**  The closed-form mu of every cluster on a frequency grid
   ``dense_factor`` times denser than tune's (log points and resonance points), then
   the general structured-singular-value routine (D-scale upper bound, power-iteration
   lower bound with its destabilising Delta) on the full 12 x 12 interconnection at the
   cluster's ``n_critical`` highest local maxima.  ``beta_dense`` is one over the larger
   of the two peaks; the two computations must agree.
2. **Envelope coverage** with the scheduler's own lookup, on fresh test states over the
   declared envelope (:mod:`aerogs_cli.validation.coverage`).
3. **Closed-loop Monte Carlo**: random payloads (mass and size anywhere in the declared
   envelope, switching once at half time), random joint sines (amplitude, frequency and
   phase with the peak rate inside the envelope's joint rate), sensor noise; the
   scheduled controller on the true plant.  Runs are seeded one by one (``seed + i``),
   simulated in vectorised batches, the batches in parallel; the result does not depend
   on the number of workers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.config import Config, PayloadEvent, ScenarioConfig, SineRef, ValidateConfig
from ..core.errors import DivergenceError, InputError
from ..execution import Executor, LocalExecutor
from ..robust import peak_mu
from ..robust.closed_form import mu_two_block
from ..robust.loops import interconnection, pd_blocks
from ..robust.ssv import mu_bounds
from ..simulation import run_metrics, simulate_batch

__all__ = ["DenseBeta", "dense_beta", "mc_scenarios", "MonteCarlo", "monte_carlo", "ValidationReport", "verdict"]


@dataclass(frozen=True)
class DenseBeta:
    """Attributes (K,): beta_dense, mu_closed (dense closed-form peak), w_peak (rad/s),
    ssv_upper, ssv_lower (general routine at the critical frequencies, max over them),
    w_crit (rad/s, where ssv_lower peaks), det_residual (|det(I - M Delta)| of the
    certificate at w_crit)."""

    beta_dense: np.ndarray
    mu_closed: np.ndarray
    w_peak: np.ndarray
    ssv_upper: np.ndarray
    ssv_lower: np.ndarray
    w_crit: np.ndarray
    det_residual: np.ndarray


#: Clusters per work item of :func:`dense_beta`.
DENSE_CHUNK = 25


def _dense_chunk(idx, *, Kp, Kd, T, gm, ga_scaled, n_grid, n_res, n_peaks, w_min, w_max, dense_factor, n_critical):
    """Dense closed-form peak and the general routine for the clusters ``idx`` (one work item)."""
    Kp, Kd, gm, ga_scaled = Kp[idx], Kd[idx], gm[idx], ga_scaled[idx]
    K = len(idx)
    pk = peak_mu(Kp, Kd, T, gm, ga_scaled, w_min=w_min, w_max=w_max, n_grid=n_grid * dense_factor,
                 n_res=max(1, n_res) * dense_factor, n_peaks=max(n_peaks, n_critical))  # fmt: skip
    # local maxima of the dense closed-form curve: the critical frequencies to recheck
    w = np.geomspace(w_min, w_max, n_grid * dense_factor)
    a, b = pd_blocks(Kp, Kd, T, w)  # (K, nw, 6)
    curve = mu_two_block(gm[:, None], ga_scaled[:, None], a, b)  # (K, nw)
    up = np.empty(K)
    lo = np.empty(K)
    wc = np.empty(K)
    res = np.empty(K)
    for k in range(K):
        c = curve[k]
        loc = np.flatnonzero((c[1:-1] >= c[:-2]) & (c[1:-1] >= c[2:])) + 1
        top = loc[np.argsort(c[loc])[::-1][:n_critical]] if len(loc) else np.array([int(np.argmax(c))])
        freqs = np.unique(np.r_[w[top], pk.w_peak[k]])
        ak, bk = pd_blocks(Kp[k], Kd[k], T, freqs)
        Gk = interconnection(ak, bk, gm[k], ga_scaled[k])  # (nf, 12, 12)
        best_u, best_l, best_w, best_r = -1.0, -1.0, np.nan, np.nan
        for j, wk in enumerate(freqs):
            r = mu_bounds(Gk[j], (6, 6))
            best_u = max(best_u, r.upper)
            if r.lower > best_l:
                best_l, best_w = r.lower, wk
                best_r = abs(np.linalg.det(np.eye(12) - Gk[j] @ r.delta))
        up[k], lo[k], wc[k], res[k] = best_u, best_l, best_w, best_r
    return pk.mu_peak, pk.w_peak, up, lo, wc, res


def dense_beta(Kp, Kd, T, gm, ga_scaled, *, n_grid, n_res, n_peaks, w_min, w_max, dense_factor, n_critical,
               progress=None, executor: Executor | None = None, n_jobs: int = 1, chunk: int = DENSE_CHUNK) -> DenseBeta:  # fmt: skip
    """Recompute every cluster's beta on a denser grid and with the general mu routine.

    Parameters
    ----------
    Kp, Kd : ndarray, shape (K, 6)
    gm, ga_scaled : ndarray, shape (K,)
        ``gamma_m`` and ``gamma_a / e_tol``.
    n_grid, n_res, n_peaks, w_min, w_max : tune's grid options (multiplied by ``dense_factor``).
    executor : Executor, optional
        Runs chunks of ``chunk`` clusters (default: ``n_jobs`` local processes); every
        cluster's numbers are computed alone, so they do not depend on chunks or workers.
    """
    K = len(Kp)
    chunks = [np.arange(i, min(i + chunk, K)) for i in range(0, K, chunk)]
    shared = dict(Kp=np.asarray(Kp, float), Kd=np.asarray(Kd, float), T=T, gm=np.asarray(gm, float),
                  ga_scaled=np.asarray(ga_scaled, float), n_grid=n_grid, n_res=n_res, n_peaks=n_peaks,
                  w_min=w_min, w_max=w_max, dense_factor=dense_factor, n_critical=n_critical)  # fmt: skip
    executor = executor if executor is not None else LocalExecutor()
    out = np.full((6, K), np.nan)
    for j, cols in executor.imap(_dense_chunk, chunks, shared=shared, n_jobs=n_jobs,
                                     task="validate: dense beta", progress=progress):
        out[:, chunks[j]] = cols
    mu_closed, w_peak, up, lo, wc, res = out
    mu = np.maximum(mu_closed, up)
    return DenseBeta(1.0 / mu, mu_closed, w_peak, up, lo, wc, res)


def mc_scenarios(cfg: Config, n: int, duration: float, seed: int) -> list[ScenarioConfig]:
    """Random scenarios inside the declared envelope (see module docstring).

    The base scenario is the built-in hover (``z = 1 m``, level attitude), not the
    config's ``[scenario]``, so that validation does not depend on the mission flown.
    Run i draws from its own generator ``seed + i``: payload mass uniform on
    ``[0, mass_max]`` and dimensions uniform on the envelope's ranges, before and after
    a switch at half time; per joint a sine whose amplitude lies in
    ``[mc_amplitude_min, joint range]`` and whose peak rate stays inside the envelope's
    joint rate.
    """
    e, base = cfg.envelope, ScenarioConfig()
    lo, hi = np.asarray(e.dims_low, float), np.asarray(e.dims_high, float)
    jlim = min(abs(e.joint_low), abs(e.joint_high))
    out = []
    for i in range(n):
        rng = np.random.default_rng(seed + i)
        loads = []
        for j in range(2):
            m = float(rng.uniform(0.0, e.mass_max))
            d = lo + rng.uniform(size=3) * (hi - lo)
            loads.append(PayloadEvent(t=j * duration / 2, mass=m, dims=tuple(float(x) for x in d)))
        refs = {}
        for name in ("eps1", "eps2"):
            amp = float(rng.uniform(min(cfg.validation.mc_amplitude_min, jlim), jlim))
            w_max = e.joint_rate / amp if amp > 0 else 1.0
            refs[name] = SineRef(amplitude=amp, frequency=float(rng.uniform(0.2 * w_max, w_max)),
                                 phase=float(rng.uniform(0, 2 * np.pi)))  # fmt: skip
        out.append(base.model_copy(update=dict(duration=duration, payload=tuple(loads), **refs)))
    return out


@dataclass(frozen=True)
class MonteCarlo:
    """Attributes (N runs): rmse, max_error (N, 6); diverged (N,) bool; diverged_at (N,) s;
    saturated_time (N,) s; payload (N, 2, 4); amplitude, frequency, phase (N, 2)."""

    rmse: np.ndarray
    max_error: np.ndarray
    diverged: np.ndarray
    diverged_at: np.ndarray
    saturated_time: np.ndarray
    payload: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray


#: Scenarios simulated together in one batch (vectorised controller and RK4 arithmetic).
MC_BATCH = 25


def _run_chunk(batch, *, model, controller, sim_cfg, k, T):
    """Simulate one batch ``(scenarios, noise seeds)`` (a work item of :func:`monte_carlo`)."""
    scenarios, seeds = batch
    outs = simulate_batch(model, controller, scenarios, sim_cfg, noise_seeds=seeds, k=k, T=T)
    res = []
    for o in outs:
        if isinstance(o, DivergenceError):
            res.append((None, o.time))
        else:
            m = run_metrics(o)
            res.append(((m.rmse, m.max_error, m.saturated_time), np.nan))
    return res


def monte_carlo(cfg: Config, built, scenarios: list[ScenarioConfig], n_jobs: int = 1, progress=None,
                executor: Executor | None = None, batch: int | None = None) -> MonteCarlo:  # fmt: skip
    """Run the scenarios in closed loop with the built controller (``BuiltController``).

    The filter constant is the design's (``built.T``, from ``gains.h5``); ``cfg`` gives
    the model, ``[simulate]`` and ``[validation]``.

    Scenarios run in batches of ``batch`` (default :data:`MC_BATCH`; lock-step,
    vectorised), the batches are the work items of ``executor`` (by default ``n_jobs``
    local processes); scenario i uses noise seed ``mc_seed + i`` whatever its batch.
    """
    if built.T is None:
        raise InputError(f"controller {built.name!r} was built without a design: its filter constant T is unknown")
    v = cfg.validation
    sim_cfg = cfg.simulate.model_copy(update=dict(noise_q=v.mc_noise_q, noise_qd=v.mc_noise_qd))
    n = len(scenarios)
    size = MC_BATCH if batch is None else batch
    chunks = [list(range(i, min(i + size, n))) for i in range(0, n, size)]
    items = [([scenarios[i] for i in c], [v.mc_seed + i for i in c]) for c in chunks]
    shared = dict(model=cfg.model, controller=built.controller, sim_cfg=sim_cfg, k=max(built.k, 1), T=built.T)
    executor = executor if executor is not None else LocalExecutor()
    rmse = np.full((n, 6), np.nan)
    mx = np.full((n, 6), np.nan)
    sat = np.full(n, np.nan)
    div_at = np.full(n, np.nan)
    done = 0
    for j, results in executor.imap(_run_chunk, items, shared=shared, n_jobs=n_jobs, task="validate: Monte Carlo"):
        for i, (res, t_div) in zip(chunks[j], results):
            if res is not None:
                rmse[i], mx[i], sat[i] = res
            div_at[i] = t_div
        done += len(chunks[j])
        if progress is not None:
            progress("validate: Monte Carlo", done, n)
    pay = np.array([[[e.mass, *e.dims] for e in sc.payload] for sc in scenarios]).reshape(n, 2, 4)
    amp = np.array([[sc.eps1.amplitude, sc.eps2.amplitude] for sc in scenarios]).reshape(n, 2)
    freq = np.array([[sc.eps1.frequency, sc.eps2.frequency] for sc in scenarios]).reshape(n, 2)
    ph = np.array([[sc.eps1.phase, sc.eps2.phase] for sc in scenarios]).reshape(n, 2)
    return MonteCarlo(rmse, mx, np.isfinite(div_at), div_at, sat, pay, amp, freq, ph)


@dataclass(frozen=True)
class ValidationReport:
    """The verdict of :func:`verdict`.

    Attributes
    ----------
    passed : bool
        No rule failed.
    reasons : tuple of str
        One sentence per failed rule (empty when passed).
    beta_dense_min : float
        Smallest dense beta over the clusters (1).
    beta_max_rel_diff : float
        Largest ``|beta_dense - beta_tune| / beta_tune`` (1).
    mc_diverged : int
        Monte Carlo runs that diverged.
    mc_max_joint_error : float
        Largest joint error of the finished runs, rad (NaN if none finished).
    mc_max_body_error : float
        Largest body error (z in m, attitude in rad) of the finished runs (NaN if none).
    mc_max_saturated_fraction : float
        Largest fraction of a finished run at an actuator limit (NaN if none).
    """

    passed: bool
    reasons: tuple[str, ...]
    beta_dense_min: float
    beta_max_rel_diff: float
    mc_diverged: int
    mc_max_joint_error: float
    mc_max_body_error: float
    mc_max_saturated_fraction: float


def verdict(rules: ValidateConfig, beta_tune, dense: DenseBeta, coverage, mc: MonteCarlo,
            n_under_calibrated: int = 0) -> ValidationReport:  # fmt: skip
    """Whether a design passes validation, and why not.

    The rules (each one a reason when it fails): every cluster's dense beta at least
    ``min_beta``; dense beta within ``beta_rel_tol`` of tune's; the general mu routine's
    lower bound not above its upper bound; envelope coverage (inside both bounds) at
    least ``min_envelope_coverage``; mu < 1 at the actual error sizes for at least
    ``min_mu_coverage`` of the test states, top-1 and blended law; no under-calibrated
    cluster; at most ``max_diverged`` diverged Monte Carlo runs; over the finished runs,
    joint error at most ``max_joint_error`` (rad), body error at most ``max_body_error``,
    saturated fraction of a run (``saturated_time / mc_duration``) at most
    ``max_saturated_fraction``.

    Parameters
    ----------
    rules : ValidateConfig
        The thresholds (``[validation]``).
    beta_tune : ndarray, shape (K,)
        Beta recorded by ``tune``.
    dense : DenseBeta
        From :func:`dense_beta` (``beta_dense``, ``ssv_lower``, ``ssv_upper`` are read).
    coverage : EnvelopeCoverage
        From :func:`aerogs_cli.validation.coverage.envelope_coverage` (its ``coverage_inside``,
        ``coverage_mu`` and ``coverage_mu_blend`` fractions are read).
    mc : MonteCarlo
        From :func:`monte_carlo` (``diverged``, ``max_error`` (N, 6), ``saturated_time`` (N,) s).
    n_under_calibrated : int
        Clusters with too few calibration states (``bounds.h5``).

    Returns
    -------
    ValidationReport
    """
    v = rules
    beta_tune = np.asarray(beta_tune, float)
    rel = np.abs(dense.beta_dense - beta_tune) / beta_tune
    finished = ~np.asarray(mc.diverged, bool)
    n_diverged = int(np.asarray(mc.diverged).sum())
    reasons = []
    n_low = int((dense.beta_dense < v.min_beta).sum())
    if n_low:
        reasons.append(f"{n_low} clusters have dense beta < {v.min_beta:g} (worst {dense.beta_dense.min():.4g})")
    if rel.max() > v.beta_rel_tol:
        reasons.append(f"dense beta differs from tune's by up to {100 * rel.max():.2f} % (> {100 * v.beta_rel_tol:g} %)")
    if not np.all(dense.ssv_lower <= dense.ssv_upper * (1 + 1e-9)):
        reasons.append("general mu routine: lower bound above upper bound")
    if coverage.coverage_inside < v.min_envelope_coverage:
        reasons.append(f"envelope coverage {100 * coverage.coverage_inside:.2f} % of test states inside both bounds (< {100 * v.min_envelope_coverage:g} %)")
    for label, frac in (("top-1", coverage.coverage_mu), ("blended", coverage.coverage_mu_blend)):
        if frac < v.min_mu_coverage:
            reasons.append(f"mu < 1 at actual error sizes for {100 * frac:.2f} % of test states, {label} law (< {100 * v.min_mu_coverage:g} %)")
    if n_under_calibrated:
        reasons.append(f"{n_under_calibrated} clusters have too few calibration states for the guarantee (raise bound.calibration_max)")
    if n_diverged > v.max_diverged:
        reasons.append(f"{n_diverged} Monte Carlo runs diverged (allowed {v.max_diverged})")
    if finished.any():
        jmax = float(np.nanmax(mc.max_error[finished][:, 4:6]))
        bmax = float(np.nanmax(mc.max_error[finished][:, 0:4]))
        satmax = float(np.nanmax(mc.saturated_time[finished])) / v.mc_duration
        if jmax > v.max_joint_error:
            reasons.append(f"max joint error {jmax:.3g} rad > {v.max_joint_error:g}")
        if bmax > v.max_body_error:
            reasons.append(f"max body error {bmax:.3g} > {v.max_body_error:g}")
        if satmax > v.max_saturated_fraction:
            reasons.append(f"saturated {100 * satmax:.1f} % of a run (> {100 * v.max_saturated_fraction:g} %)")
    else:
        jmax = bmax = satmax = float("nan")
    return ValidationReport(not reasons, tuple(reasons), float(dense.beta_dense.min()), float(rel.max()),
                            n_diverged, jmax, bmax, satmax)  # fmt: skip
