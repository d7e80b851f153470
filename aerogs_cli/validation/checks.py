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
from ..robust.certified import certified_peak_mu
from ..robust.closed_form import mu_two_block
from ..robust.frequency import FrequencyGrid
from ..robust.loops import interconnection, pd_blocks
from ..robust.ssv import mu_bounds
from ..simulation import run_metrics, simulate_batch

__all__ = ["Check", "DenseBeta", "dense_beta", "mc_scenarios", "MonteCarlo", "monte_carlo", "ValidationReport", "verdict"]


@dataclass(frozen=True)
class DenseBeta:
    """Attributes (K,): beta_dense (1 / the largest upper bound), mu_closed (dense
    closed-form peak attained at a frequency), mu_certified (proven upper bound of the
    closed form over all frequencies, within 1e-4 of mu_closed), w_peak (rad/s),
    ssv_upper, ssv_lower (general routine at the critical frequencies, max over them),
    w_crit (rad/s, where ssv_lower peaks), det_residual (|det(I - M Delta)| of the
    certificate at w_crit)."""

    beta_dense: np.ndarray
    mu_closed: np.ndarray
    mu_certified: np.ndarray
    w_peak: np.ndarray
    ssv_upper: np.ndarray
    ssv_lower: np.ndarray
    w_crit: np.ndarray
    det_residual: np.ndarray


#: Clusters per work item of :func:`dense_beta`.
DENSE_CHUNK = 25


def _dense_chunk(idx, *, Kp, Kd, T, gm, ga_scaled, grid: FrequencyGrid, n_critical):
    """Dense closed-form peak and the general routine for the clusters ``idx`` (one work item)."""
    Kp, Kd, gm, ga_scaled = Kp[idx], Kd[idx], gm[idx], ga_scaled[idx]
    K = len(idx)
    cp = certified_peak_mu(Kp, Kd, T, gm, ga_scaled, **grid.with_(n_peaks=max(grid.n_peaks, n_critical)).options(),
                           rtol=1e-4)  # fmt: skip
    # local maxima of the dense closed-form curve: the critical frequencies to recheck
    w = grid.points()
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
        freqs = np.unique(np.r_[w[top], cp.w_lower[k]])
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
    return cp.lower, cp.upper, cp.w_lower, up, lo, wc, res


def dense_beta(Kp, Kd, T, gm, ga_scaled, grid: FrequencyGrid, *, dense_factor, n_critical, progress=None,
               executor: Executor | None = None, n_jobs: int = 1, chunk: int = DENSE_CHUNK) -> DenseBeta:  # fmt: skip
    """Recompute every cluster's beta on a denser grid and with the general mu routine.

    Parameters
    ----------
    Kp, Kd : ndarray, shape (K, 6)
    gm, ga_scaled : ndarray, shape (K,)
        ``gamma_m`` and ``gamma_a / e_tol``.
    grid : FrequencyGrid
        Tune's search grid; the recheck runs on :meth:`FrequencyGrid.denser` ``(dense_factor)``.
    executor : Executor, optional
        Runs chunks of ``chunk`` clusters (default: ``n_jobs`` local processes); every
        cluster's numbers are computed alone, so they do not depend on chunks or workers.
    """
    K = len(Kp)
    chunks = [np.arange(i, min(i + chunk, K)) for i in range(0, K, chunk)]
    shared = dict(Kp=np.asarray(Kp, float), Kd=np.asarray(Kd, float), T=T, gm=np.asarray(gm, float),
                  ga_scaled=np.asarray(ga_scaled, float), grid=grid.denser(dense_factor), n_critical=n_critical)  # fmt: skip
    executor = executor if executor is not None else LocalExecutor()
    out = np.full((7, K), np.nan)
    for j, cols in executor.imap(_dense_chunk, chunks, shared=shared, n_jobs=n_jobs,
                                     task="validate: dense beta", progress=progress):
        out[:, chunks[j]] = cols
    mu_closed, mu_cert, w_peak, up, lo, wc, res = out
    mu = np.maximum(mu_cert, up)
    return DenseBeta(1.0 / mu, mu_closed, mu_cert, w_peak, up, lo, wc, res)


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
    saturated_time (N,) s; payload (N, 2, 4); amplitude, frequency, phase (N, 2); with
    flown bounds: flown_steps, flown_outside, flown_longest (N,) control steps of the run, of
    them outside both bounds of the cluster the law used, longest consecutive stretch
    outside (NaN for a diverged run; None without flown bounds)."""

    rmse: np.ndarray
    max_error: np.ndarray
    diverged: np.ndarray
    diverged_at: np.ndarray
    saturated_time: np.ndarray
    payload: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray
    flown_steps: np.ndarray | None = None
    flown_outside: np.ndarray | None = None
    flown_longest: np.ndarray | None = None


#: Scenarios simulated together in one batch (vectorised controller and RK4 arithmetic).
MC_BATCH = 25


def _run_chunk(batch, *, model, controller, sim_cfg, k, T, flown=None):
    """Simulate one batch ``(scenarios, noise seeds)`` (a work item of :func:`monte_carlo`)."""
    from .coverage import flown_inside, longest_run

    scenarios, seeds = batch
    outs = simulate_batch(model, controller, scenarios, sim_cfg, noise_seeds=seeds, k=k, T=T)
    res = []
    for o in outs:
        if isinstance(o, DivergenceError):
            res.append((None, o.time, None))
        else:
            m = run_metrics(o)
            cov = None
            if flown is not None:
                outside = ~flown_inside(flown, o.q, o.qd, o.payload, o.neighbors[:, 0])
                cov = (len(outside), int(outside.sum()), longest_run(outside))
            res.append(((m.rmse, m.max_error, m.saturated_time), np.nan, cov))
    return res


def monte_carlo(cfg: Config, built, scenarios: list[ScenarioConfig], n_jobs: int = 1, progress=None,
                executor: Executor | None = None, batch: int | None = None, flown=None) -> MonteCarlo:  # fmt: skip
    """Run the scenarios in closed loop with the built controller (``BuiltController``).

    The filter constant is the design's (``built.T``, from ``gains.h5``); ``cfg`` gives
    the model, ``[simulate]`` and ``[validation]``.

    Scenarios run in batches of ``batch`` (default :data:`MC_BATCH`; lock-step,
    vectorised), the batches are the work items of ``executor`` (by default ``n_jobs``
    local processes); scenario i uses noise seed ``mc_seed + i`` whatever its batch.  With
    ``flown`` (:class:`~aerogs_cli.validation.coverage.FlownBounds`) every step of every
    finished run is checked against both calibrated bounds of the cluster the law used.
    """
    if built.T is None:
        raise InputError(f"controller {built.name!r} was built without a design: its filter constant T is unknown")
    v = cfg.validation
    sim_cfg = cfg.simulate.model_copy(update=dict(noise_q=v.mc_noise_q, noise_qd=v.mc_noise_qd))
    n = len(scenarios)
    size = MC_BATCH if batch is None else batch
    chunks = [list(range(i, min(i + size, n))) for i in range(0, n, size)]
    items = [([scenarios[i] for i in c], [v.mc_seed + i for i in c]) for c in chunks]
    from ..airframe import airframe

    shared = dict(model=airframe(cfg), controller=built.controller, sim_cfg=sim_cfg, k=max(built.k, 1), T=built.T,
                  flown=flown)  # fmt: skip
    executor = executor if executor is not None else LocalExecutor()
    rmse = np.full((n, 6), np.nan)
    mx = np.full((n, 6), np.nan)
    sat = np.full(n, np.nan)
    div_at = np.full(n, np.nan)
    fl = np.full((3, n), np.nan)
    done = 0
    for j, results in executor.imap(_run_chunk, items, shared=shared, n_jobs=n_jobs, task="validate: Monte Carlo"):
        for i, (res, t_div, cov) in zip(chunks[j], results):
            if res is not None:
                rmse[i], mx[i], sat[i] = res
            if cov is not None:
                fl[:, i] = cov
            div_at[i] = t_div
        done += len(chunks[j])
        if progress is not None:
            progress("validate: Monte Carlo", done, n)
    pay = np.array([[[e.mass, *e.dims] for e in sc.payload] for sc in scenarios]).reshape(n, 2, 4)
    amp = np.array([[sc.eps1.amplitude, sc.eps2.amplitude] for sc in scenarios]).reshape(n, 2)
    freq = np.array([[sc.eps1.frequency, sc.eps2.frequency] for sc in scenarios]).reshape(n, 2)
    ph = np.array([[sc.eps1.phase, sc.eps2.phase] for sc in scenarios]).reshape(n, 2)
    cols = (fl[0], fl[1], fl[2]) if flown is not None else (None, None, None)
    return MonteCarlo(rmse, mx, np.isfinite(div_at), div_at, sat, pay, amp, freq, ph, *cols)


@dataclass(frozen=True)
class Check:
    """One rule of :func:`verdict`: what was measured against which threshold.

    Attributes
    ----------
    rule : str
        What is checked, with its unit (``"Monte Carlo: largest joint error [rad]"``).
    measured : str
        The measured value, formatted in that unit.
    threshold : str
        The pass condition (``"<= 0.25"``).
    source : str
        Where the threshold comes from (``"validation.max_joint_error"``, or ``"fixed"``).
    passed : bool
    """

    rule: str
    measured: str
    threshold: str
    source: str
    passed: bool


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
    checks : tuple of Check
        Every rule of the decision, passed or not, in the order of ``reasons``.
    """

    passed: bool
    reasons: tuple[str, ...]
    beta_dense_min: float
    beta_max_rel_diff: float
    mc_diverged: int
    mc_max_joint_error: float
    mc_max_body_error: float
    mc_max_saturated_fraction: float
    checks: tuple[Check, ...] = ()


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
    reasons: list[str] = []
    checks: list[Check] = []

    def check(ok: bool, rule: str, measured: str, threshold: str, source: str, reason: str) -> None:
        checks.append(Check(rule, measured, threshold, source, bool(ok)))
        if not ok:
            reasons.append(reason)

    n_low = int((dense.beta_dense < v.min_beta).sum())
    check(not n_low, "dense beta, smallest over the clusters [1]", f"{dense.beta_dense.min():.4g}", f">= {v.min_beta:g}",
          "validation.min_beta", f"{n_low} clusters have dense beta < {v.min_beta:g} (worst {dense.beta_dense.min():.4g})")
    check(rel.max() <= v.beta_rel_tol, "dense beta against tune's, largest relative difference [%]",
          f"{100 * rel.max():.3f}", f"<= {100 * v.beta_rel_tol:g}", "validation.beta_rel_tol",
          f"dense beta differs from tune's by up to {100 * rel.max():.2f} % (> {100 * v.beta_rel_tol:g} %)")
    excess = float(np.max((dense.ssv_lower - dense.ssv_upper) / dense.ssv_upper))
    check(np.all(dense.ssv_lower <= dense.ssv_upper * (1 + 1e-9)), "general mu routine: (lower - upper bound) / upper, largest [1]",
          f"{excess:.2e}", "<= 1e-9", "fixed", "general mu routine: lower bound above upper bound")
    check(coverage.coverage_inside >= v.min_envelope_coverage, "envelope test states inside both bounds [%]",
          f"{100 * coverage.coverage_inside:.2f}", f">= {100 * v.min_envelope_coverage:g}", "validation.min_envelope_coverage",
          f"envelope coverage {100 * coverage.coverage_inside:.2f} % of test states inside both bounds (< {100 * v.min_envelope_coverage:g} %)")
    for label, frac in (("top-1", coverage.coverage_mu), ("blended", coverage.coverage_mu_blend)):
        check(frac >= v.min_mu_coverage, f"envelope test states with mu < 1 at their actual error sizes, {label} law [%]",
              f"{100 * frac:.2f}", f">= {100 * v.min_mu_coverage:g}", "validation.min_mu_coverage",
              f"mu < 1 at actual error sizes for {100 * frac:.2f} % of test states, {label} law (< {100 * v.min_mu_coverage:g} %)")
    check(not n_under_calibrated, "clusters with too few calibration states", str(n_under_calibrated), "0", "fixed",
          f"{n_under_calibrated} clusters have too few calibration states for the guarantee (raise bound.calibration_max)")
    check(n_diverged <= v.max_diverged, "Monte Carlo runs diverged", f"{n_diverged} of {len(finished)}",
          f"<= {v.max_diverged}", "validation.max_diverged", f"{n_diverged} Monte Carlo runs diverged (allowed {v.max_diverged})")
    if finished.any():
        err = np.asarray(mc.max_error)[finished]
        jmax = float(np.nanmax(err[:, 4:6]))
        bmax = float(np.nanmax(err[:, 0:4]))
        zmax, amax = float(np.nanmax(err[:, 0])), float(np.nanmax(err[:, 1:4]))
        satmax = float(np.nanmax(mc.saturated_time[finished])) / v.mc_duration
        check(jmax <= v.max_joint_error, "Monte Carlo: largest joint error [rad]", f"{jmax:.4g}",
              f"<= {v.max_joint_error:g}", "validation.max_joint_error", f"max joint error {jmax:.3g} rad > {v.max_joint_error:g}")
        check(bmax <= v.max_body_error, "Monte Carlo: largest body error, z [m] and attitude [rad]",
              f"z {zmax:.4g} m, attitude {amax:.4g} rad", f"<= {v.max_body_error:g} (m for z, rad for attitude)",
              "validation.max_body_error", f"max body error {bmax:.3g} > {v.max_body_error:g} (m for z, rad for attitude)")
        check(satmax <= v.max_saturated_fraction, "Monte Carlo: largest share of a run at an actuator limit [%]",
              f"{100 * satmax:.2f}", f"<= {100 * v.max_saturated_fraction:g}", "validation.max_saturated_fraction",
              f"saturated {100 * satmax:.1f} % of a run (> {100 * v.max_saturated_fraction:g} %)")
    else:
        jmax = bmax = satmax = float("nan")
    return ValidationReport(not reasons, tuple(reasons), float(dense.beta_dense.min()), float(rel.max()),
                            n_diverged, jmax, bmax, satmax, tuple(checks))  # fmt: skip
