"""Independent checks of a finished design (``validate`` stage).

1. **Dense beta.**  The closed-form mu of every cluster on a frequency grid
   ``dense_factor`` times denser than tune's (log points and resonance points), then
   the general structured-singular-value routine (D-scale upper bound, power-iteration
   lower bound with its destabilising Delta) on the full 12 x 12 interconnection at the
   cluster's ``n_critical`` highest local maxima.  ``beta_dense`` is one over the larger
   of the two peaks; the two computations must agree.
2. **Held-out coverage** with the scheduler's own lookup, on fresh states.
3. **Closed-loop Monte Carlo**: random payloads (mass and size anywhere in the sampled
   ranges, switching once at half time), random joint sines (amplitude, frequency and
   phase with the peak rate inside the sampled joint-rate range), sensor noise; the
   scheduled controller on the true plant.  Runs are seeded one by one (``seed + i``),
   simulated in vectorised batches, the batches in parallel; the result does not depend
   on the number of workers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits

from .config import Config, PayloadEvent, ScenarioConfig, SineRef
from .errors import DivergenceError
from .robust import peak_mu
from .robust.closed_form import mu_two_block
from .robust.loops import interconnection, pd_blocks
from .robust.ssv import mu_bounds
from .simulation import run_metrics, simulate_batch

__all__ = ["DenseBeta", "dense_beta", "mc_scenarios", "MonteCarlo", "monte_carlo"]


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


def dense_beta(Kp, Kd, T, gm, ga_scaled, *, n_grid, n_res, n_peaks, w_min, w_max, dense_factor, n_critical,
               progress=None) -> DenseBeta:  # fmt: skip
    """Recompute every cluster's beta on a denser grid and with the general mu routine.

    Parameters
    ----------
    Kp, Kd : ndarray, shape (K, 6)
    gm, ga_scaled : ndarray, shape (K,)
        ``gamma_m`` and ``gamma_a / e_tol``.
    n_grid, n_res, n_peaks, w_min, w_max : tune's grid options (multiplied by ``dense_factor``).
    """
    K = len(Kp)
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
        if progress is not None:
            progress("validate: dense beta", k + 1, K)
    mu = np.maximum(pk.mu_peak, up)
    return DenseBeta(1.0 / mu, pk.mu_peak, pk.w_peak, up, lo, wc, res)


def mc_scenarios(cfg: Config, n: int, duration: float, seed: int) -> list[ScenarioConfig]:
    """Random scenarios inside the sampled ranges (see module docstring).

    The base (z held at 1 m, attitude held level, starting on the reference) is the
    built-in default scenario, not the config's ``[scenario]``: a mission is not part of
    the design's validation.
    """
    s, base = cfg.sample, ScenarioConfig()
    dims = np.asarray(s.dimensions, float)
    jlim = min(abs(s.joint_low), abs(s.joint_high))
    out = []
    for i in range(n):
        rng = np.random.default_rng(seed + i)
        loads = []
        for j in range(2):
            m = float(rng.uniform(min(s.masses), max(s.masses)))
            d = dims.min(axis=0) + rng.uniform(size=3) * (dims.max(axis=0) - dims.min(axis=0))
            loads.append(PayloadEvent(t=j * duration / 2, mass=m, dims=tuple(float(x) for x in d)))
        refs = {}
        for name in ("eps1", "eps2"):
            amp = float(rng.uniform(min(cfg.validation.mc_amplitude_min, jlim), jlim))
            w_max = s.max_joint_rate / amp if amp > 0 else 1.0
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


def _run_chunk(model, controller, scenarios, sim_cfg, seeds, k, T, threads):
    with threadpool_limits(threads):
        outs = simulate_batch(model, controller, scenarios, sim_cfg, noise_seeds=seeds, k=k, T=T)
    res = []
    for o in outs:
        if isinstance(o, DivergenceError):
            res.append((None, o.time))
        else:
            m = run_metrics(o)
            res.append(((m.rmse, m.max_error, m.saturated_time), np.nan))
    return res


def monte_carlo(cfg: Config, built, scenarios: list[ScenarioConfig], n_jobs: int = 1, progress=None) -> MonteCarlo:
    """Run the scenarios in closed loop with the built controller (``BuiltController``).

    Scenarios run in batches of :data:`MC_BATCH` (lock-step, vectorised), the batches on
    ``n_jobs`` processes; scenario i uses noise seed ``mc_seed + i`` whatever its batch.
    """
    v = cfg.validation
    sim_cfg = cfg.simulate.model_copy(update=dict(noise_q=v.mc_noise_q, noise_qd=v.mc_noise_qd))
    n = len(scenarios)
    chunks = [list(range(i, min(i + MC_BATCH, n))) for i in range(0, n, MC_BATCH)]
    threads = max(1, 2 // max(1, n_jobs))
    jobs = [
        delayed(_run_chunk)(cfg.model, built.controller, [scenarios[i] for i in c], sim_cfg,
                            [v.mc_seed + i for i in c], max(built.k, 1), cfg.tune.T, threads)
        for c in chunks
    ]  # fmt: skip
    if n_jobs > 1 and len(jobs) > 1:
        it = Parallel(n_jobs=n_jobs, return_as="generator")(jobs)
    else:
        it = (f(*a, **kw) for f, a, kw in jobs)
    rmse = np.full((n, 6), np.nan)
    mx = np.full((n, 6), np.nan)
    sat = np.full(n, np.nan)
    div_at = np.full(n, np.nan)
    done = 0
    for c, results in zip(chunks, it):
        for i, (res, t_div) in zip(c, results):
            if res is not None:
                rmse[i], mx[i], sat[i] = res
            div_at[i] = t_div
        done += len(c)
        if progress is not None:
            progress("validate: Monte Carlo", done, n)
    pay = np.array([[[e.mass, *e.dims] for e in sc.payload] for sc in scenarios]).reshape(n, 2, 4)
    amp = np.array([[sc.eps1.amplitude, sc.eps2.amplitude] for sc in scenarios]).reshape(n, 2)
    freq = np.array([[sc.eps1.frequency, sc.eps2.frequency] for sc in scenarios]).reshape(n, 2)
    ph = np.array([[sc.eps1.phase, sc.eps2.phase] for sc in scenarios]).reshape(n, 2)
    return MonteCarlo(rmse, mx, np.isfinite(div_at), div_at, sat, pay, amp, freq, ph)
