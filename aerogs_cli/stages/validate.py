"""``validate``: dense beta with the general mu routine, coverage, Monte Carlo -> validation.h5."""

from __future__ import annotations

import numpy as np

from ..artifacts import Dataset
from ..pipeline import Context, StageOutput, StageSpec, register


def build(ctx: Context) -> StageOutput:
    # heavy imports here, so that `aerogs --help` and `status` start fast
    from ..design.folder import design_of
    from ..validation.coverage import envelope_coverage
    from ..plots.figures import validation_figure
    from ..design.sampling import envelope_states
    from ..validation.checks import dense_beta, mc_scenarios, monte_carlo, verdict
    from ..robust.frequency import FrequencyGrid
    from ..airframe import airframe
    cfg, v, t = ctx.cfg, ctx.cfg.validation, ctx.cfg.tune
    s, c, b, g = (ctx.input(x) for x in ("sample", "cluster", "bound", "tune"))
    design = design_of(s, c, b, g)  # the design, read once: every constant below is its
    gm, ga, e_tol, T = design.gamma_m, design.gamma_a, design.e_tol, design.T
    grid = FrequencyGrid.of(t)
    db = dense_beta(design.Kp, design.Kd, T, gm, ga / e_tol, grid, dense_factor=v.dense_factor,
                    n_critical=v.n_critical, progress=ctx.report, executor=ctx.executor,
                    n_jobs=v.n_jobs)  # fmt: skip
    from ..design.formulations import formulation

    au = formulation(design.formulation).a_units
    # envelope coverage on fresh test states, with the scheduler's own lookup and blend
    sc = cfg.scheduler
    built = design.controller("scheduled", cfg)
    from ..design.schedule import bind_envelope

    states = envelope_states(bind_envelope(cfg.envelope, design.airframe), v.envelope_samples, v.envelope_seed)
    cov = envelope_coverage(design, built.controller.lookup, states, grid, progress=ctx.report,
                            executor=ctx.executor, n_jobs=v.n_jobs)  # fmt: skip
    # closed-loop Monte Carlo with the scheduled controller
    scenarios = mc_scenarios(cfg, v.mc_scenarios, v.mc_duration, v.mc_seed)
    from ..validation.coverage import flown_bounds

    flown = flown_bounds(design)
    mc = monte_carlo(cfg, built, scenarios, n_jobs=v.n_jobs, progress=ctx.report, executor=ctx.executor, flown=flown)
    fs = _flown_summary(mc, 1.0 / cfg.simulate.control_rate)

    beta_t = design.beta
    rep = verdict(v, beta_t, db, cov, mc, n_under_calibrated=int(b.attrs.get("n_under_calibrated", 0)))
    passed, reasons = rep.passed, list(rep.reasons)
    jmax, bmax, satmax = rep.mc_max_joint_error, rep.mc_max_body_error, rep.mc_max_saturated_fraction

    datasets = {
        "beta_dense": Dataset(db.beta_dense, "1", "1 / max(proven closed-form bound over all frequencies, general routine's upper bound)"),
        "beta_tune": Dataset(beta_t, "1", "beta recorded by tune"),
        "mu_closed_dense": Dataset(db.mu_closed, "1", "closed-form mu peak attained on the dense grid (a lower value)"),
        "mu_certified_dense": Dataset(db.mu_certified, "1", "proven upper bound of the closed-form mu over all frequencies"),
        "w_peak": Dataset(db.w_peak, "rad/s", "frequency of the dense closed-form peak"),
        "ssv_upper": Dataset(db.ssv_upper, "1", "general routine: D-scaled upper bound at the critical frequencies"),
        "ssv_lower": Dataset(db.ssv_lower, "1", "general routine: power-iteration lower bound"),
        "w_crit": Dataset(db.w_crit, "rad/s", "frequency of the largest lower bound"),
        "certificate_residual": Dataset(db.det_residual, "1", "|det(I - M Delta)| of the destabilising Delta"),
        "envelope/q": Dataset(states.q, "m, rad", "fresh test states over the envelope: q"),
        "envelope/qd": Dataset(states.qd, "m/s, rad/s", "test states: q_dot"),
        "envelope/payload": Dataset(states.payload, "kg, m, m, m", "test states: payload [m_p, a, b, c]"),
        "envelope/schedule": Dataset(states.schedule, "SI", "test states: schedule vectors"),
        "envelope/clusters": Dataset(cov.clusters, "1", f"the scheduler's clusters, nearest first ({sc.lookup} lookup)"),
        "envelope/weights": Dataset(cov.weights, "1", "the weights the law blends with (the lookup's, the others capped at the nearest cluster's blend_cap)"),
        "envelope/delta_m": Dataset(cov.delta_m, "1", "actual ||Delta_m|| against the top-1 cluster"),
        "envelope/delta_a": Dataset(cov.delta_a, au, "actual ||Delta_a|| against the top-1 cluster"),
        "envelope/inside": Dataset(cov.inside, "1", "both inside the top-1 cluster's bounds"),
        "envelope/mu_actual": Dataset(cov.mu_actual, "1", "upper bound (all frequencies) of the top-1 loop's mu at the actual error sizes"),
        "envelope/delta_m_blend": Dataset(cov.delta_m_blend, "1", "actual ||Delta_m|| of the blended nominal"),
        "envelope/delta_a_blend": Dataset(cov.delta_a_blend, au, "actual ||Delta_a|| of the blended nominal"),
        "envelope/mu_blend": Dataset(cov.mu_blend, "1", "upper bound (all frequencies) of the blended loop's mu at its actual error sizes, bisected only until it is below 1 (a cross-check; the tight bound is not sought)"),
        "mc/rmse": Dataset(mc.rmse, "m, rad", "per-run RMSE per coordinate (NaN if diverged)"),
        "mc/max_error": Dataset(mc.max_error, "m, rad", "per-run max |error|"),
        "mc/diverged": Dataset(mc.diverged, "1", "run diverged"),
        "mc/diverged_at": Dataset(mc.diverged_at, "s", "divergence time (NaN if none)"),
        "mc/saturated_time": Dataset(mc.saturated_time, "s", "time at an actuator limit"),
        "mc/payload": Dataset(mc.payload, "kg, m, m, m", "payload before and after the mid-run switch"),
        "mc/amplitude": Dataset(mc.amplitude, "rad", "joint sine amplitudes"),
        "mc/frequency": Dataset(mc.frequency, "rad/s", "joint sine frequencies"),
        "mc/phase": Dataset(mc.phase, "rad", "joint sine phases"),
        "flown/steps": Dataset(mc.flown_steps, "1", "control steps of each Monte Carlo flight (NaN: diverged)"),
        "flown/outside_steps": Dataset(mc.flown_outside, "1", "steps whose true model error is outside either calibrated bound of the cluster the law used (top-1)"),
        "flown/inside_fraction": Dataset(1.0 - mc.flown_outside / mc.flown_steps, "1", "fraction of each flight's time inside both bounds of the cluster used"),
        "flown/longest_excursion_steps": Dataset(mc.flown_longest, "1", "longest run of consecutive steps outside, per flight"),
        "flown/longest_excursion": Dataset(mc.flown_longest / cfg.simulate.control_rate, "s", "longest excursion outside, per flight"),
    }
    pct = lambda x, p: float(np.nanpercentile(x, p)) if np.isfinite(x).any() else float("nan")  # noqa: E731
    attrs = {
        "passed": passed,
        "reasons": reasons or ["all checks passed"],
        "beta_dense_min": rep.beta_dense_min,
        "beta_max_rel_diff": rep.beta_max_rel_diff,
        "coverage_lookup": sc.lookup,
        "coverage_inside": cov.coverage_inside,
        "coverage_mu": cov.coverage_mu,
        "coverage_mu_blend": cov.coverage_mu_blend,
        "envelope_samples": v.envelope_samples,
        "mc_runs": v.mc_scenarios,
        "mc_diverged": rep.mc_diverged,
        "mc_max_joint_error": jmax,
        "mc_max_body_error": bmax,
        "mc_max_saturated_fraction": satmax,
        "blend_cap_min": float(np.min(g["blend_cap"])),
        "blend_cap_median": float(np.median(g["blend_cap"])),
        "blend_clusters_alone": int((g["blend_cap"] == 0).sum()),
        "flown_inside_fraction": fs["inside"],
        "flown_outside_ucb": fs["ucb"],
        "flown_flights_with_excursion": fs["flights"],
        "flown_flights_ucb": fs["flights_ucb"],
        "flown_longest_excursion_s": fs["longest_s"],
    }
    summary = [
        ("dense beta min (general routine agrees)", f"{rep.beta_dense_min:.4g} (max rel. diff to tune {100 * rep.beta_max_rel_diff:.3f} %)"),
        ("general mu routine: max (upper - lower)", f"{np.max(db.ssv_upper - db.ssv_lower):.2e}"),
        (f"envelope coverage ({v.envelope_samples:,} test states, {sc.lookup} lookup)",
         f"inside both bounds {100 * cov.coverage_inside:.2f} %; mu < 1 at actual sizes: top-1 {100 * cov.coverage_mu:.2f} %, blended {100 * cov.coverage_mu_blend:.2f} %"),
        ("the law that flies: blend certified over every weight vector (cap on the others' weight)",
         _blend_text(g)),
        ("Monte Carlo runs / diverged", f"{v.mc_scenarios} / {rep.mc_diverged}"),
        ("MC joint RMSE p50 / p95 [rad]", f"{pct(mc.rmse[:, 4:], 50):.4g} / {pct(mc.rmse[:, 4:], 95):.4g}"),
        ("MC max joint error / body error", f"{jmax:.4g} rad / " + _body_error(mc)),
        ("MC max saturated fraction", f"{100 * satmax:.2f} %"),
        ("flown states inside both bounds of the cluster used (MC time)", fs["text"]),
        ("result", "PASSED" if passed else "FAILED: " + "; ".join(reasons)),
    ]  # fmt: skip
    identity = [
        ("config", f"{ctx.config_path or '(not from a file)'} (sha256 {ctx.config_sha256[:12]})"),
        ("design checked (content sha256, first 12 hex digits)",
         ", ".join(f"{a.path.name} {a.content_sha256[:12]}" for a in (s, c, b, g))),
        ("clusters", f"{len(beta_t)} ({design.formulation} formulation, e_tol {e_tol:g})"),
    ]
    coords = tuple(airframe(cfg).names)
    report = _report(identity, rep.checks, summary, mc, cov, coords)
    figures = {
        "validation.png": lambda p: validation_figure(p, beta_t, db.beta_dense, mc.rmse, mc.max_error,
                                                            coords=coords),
        "validation.md": lambda p: p.write_text(report),
    }
    return StageOutput(datasets=datasets, attrs=attrs, seed=v.mc_seed, summary=summary,
                       failures=[] if passed else reasons, figures=figures)  # fmt: skip


def _blend_text(g) -> str:
    """What the tune stage proved of the blend (gains.h5 ``blend_cap``, ``blend_ratio``)."""
    cap, ratio = g["blend_cap"], g["blend_ratio"]
    on = cap > 0
    if not on.any():
        return f"every cluster flies alone (nearest cluster's mu certificate); {g.attrs.get('blend_certificate', '')}"
    return (f"cap min / median / max {np.min(cap):.3g} / {np.median(cap):.3g} / {np.max(cap):.3g}; "
            f"{int((cap >= 1).sum())} of {len(cap)} blend freely, {int((~on).sum())} fly alone; "
            f"largest proven residual ratio {np.floor(np.max(ratio[on]) * 1e6) / 1e6:.6f} (< 1, rounded down)")


def _body_error(mc) -> str:
    """The largest body errors of the finished runs, z and attitude apart (m, rad)."""
    ok = ~np.asarray(mc.diverged, bool)
    if not ok.any():
        return "none finished"
    err = mc.max_error[ok]
    return f"z {np.nanmax(err[:, 0]):.4g} m, attitude {np.nanmax(err[:, 1:4]):.4g} rad"


def _flown_summary(mc, dt: float, delta: float = 0.05) -> dict:
    """Flown-state coverage over the finished Monte Carlo flights, with flight-level
    confidence bounds.  The flights are independent draws of the Monte Carlo distribution;
    with confidence ``1 - delta`` each:

    * the expected time fraction outside is at most ``mean + sqrt(2 V ln(2/delta) / N)
      + 7 ln(2/delta) / (3 (N - 1))`` (empirical Bernstein, Maurer & Pontil 2009; ``V`` the
      sample variance of the per-flight fractions, each in [0, 1]);
    * the probability that a flight leaves at all is at most the Clopper-Pearson upper
      bound of the flights that did.
    """
    from scipy.stats import beta as beta_dist

    ok = np.isfinite(mc.flown_steps)
    n = int(ok.sum())
    if n == 0:
        nan = float("nan")
        return dict(inside=nan, ucb=nan, flights=0, flights_ucb=nan, longest_s=nan, text="no finished flight")
    frac_out = mc.flown_outside[ok] / mc.flown_steps[ok]
    inside = 1.0 - float(mc.flown_outside[ok].sum() / mc.flown_steps[ok].sum())
    log_term = np.log(2.0 / delta)
    if n > 1:
        ucb = float(frac_out.mean() + np.sqrt(2.0 * frac_out.var(ddof=1) * log_term / n) + 7.0 * log_term / (3.0 * (n - 1)))
    else:
        ucb = 1.0
    ucb = min(ucb, 1.0)
    flights = int((mc.flown_outside[ok] > 0).sum())
    flights_ucb = 1.0 if flights == n else float(beta_dist.ppf(1.0 - delta, flights + 1, n - flights))
    longest = int(np.max(mc.flown_longest[ok]))
    text = (f"{100 * inside:.3f} %; {flights} of {n} flights leave; longest {longest * dt:.3g} s ({longest} steps); "
            f"with confidence {1 - delta:g} each: expected time outside <= {100 * ucb:.2g} % (empirical Bernstein), "
            f"a flight leaves with probability <= {100 * flights_ucb:.2g} % (Clopper-Pearson), over {n} flights")  # fmt: skip
    return dict(inside=inside, ucb=ucb, flights=flights, flights_ucb=flights_ucb, longest_s=longest * dt, text=text)


def _cell(text) -> str:
    """A Markdown table cell: a literal | would end the cell."""
    return str(text).replace("|", "\\|")


def _report(identity, checks, summary, mc, cov, coords) -> str:
    """validation.md: which design and config, every rule of the verdict with its threshold,
    the summary, and the Monte Carlo error per coordinate (units in every header)."""
    passed = all(ch.passed for ch in checks)
    lines = ["# aerogs validation report", "", f"**{'PASSED' if passed else 'FAILED'}**", "",
             "| what | value |", "|---|---|"]  # fmt: skip
    lines += [f"| {_cell(k)} | {_cell(v)} |" for k, v in identity]
    lines += ["", "## Rules of the decision", "", "| rule | measured | threshold | from | result |", "|---|---|---|---|---|"]
    lines += [f"| {_cell(ch.rule)} | {_cell(ch.measured)} | {_cell(ch.threshold)} | {_cell(ch.source)} | "
              f"{'pass' if ch.passed else 'FAIL'} |" for ch in checks]  # fmt: skip
    lines += ["", "## Summary", "", "| check | result |", "|---|---|"]
    lines += [f"| {_cell(k)} | {_cell(v)} |" for k, v in summary]
    lines += ["", "## Monte Carlo tracking error per coordinate (finished runs)", "",
              "| coordinate | unit | RMSE p50 | RMSE p95 | largest abs. error |", "|---|---|---|---|---|"]  # fmt: skip
    ok = ~mc.diverged
    for j, name in enumerate(coords):  # the airframe's coordinates (n of them)
        if ok.any():
            r, m = mc.rmse[ok, j], mc.max_error[ok, j]
            unit = "m" if name == "z" else "rad"
            lines.append(f"| {name} | {unit} | {np.percentile(r, 50):.4g} | {np.percentile(r, 95):.4g} | {m.max():.4g} |")
    return "\n".join(lines) + "\n"


SPEC = register(
    StageSpec(
        name="validate",
        filename="validation.h5",
        # the Monte Carlo sets its own noise and runs the scheduled controller only, on the
        # configured engine (the compiled and Python loops agree to rounding, not bit for bit);
        # of [tune] it reads the frequency grid (the gains, T and e_tol are gains.h5's)
        sections=(
            "validation",
            "simulate.engine",
            "simulate.plant_rate",
            "simulate.control_rate",
            "simulate.saturation",
            "simulate.delay_steps",
            "simulate.declared_lag",
            "simulate.declared_mass_scale",
            "simulate.disturbance",
            "simulate.disturbance_start",
            "simulate.disturbance_end",
            "simulate.divergence_error",
            "envelope",
            "scheduler",
            "model",
            "airframe",
            "tune.n_grid",
            "tune.n_resonance",
            "tune.n_peaks",
            "tune.w_min",
            "tune.w_max",
        ),
        ignore=("validation.n_jobs", "scheduler.n_candidates"),
        inputs=("sample", "cluster", "bound", "tune"),
        build=build,
        required_datasets=("beta_dense", "flown/steps", "flown/outside_steps", "flown/inside_fraction",
                           "flown/longest_excursion_steps", "flown/longest_excursion"),
        required_attrs=("passed",),
        outputs=("validation.png", "validation.md"),
        description="dense-grid beta (general mu routine), envelope coverage, closed-loop Monte Carlo (exit 1 on fail)",
    )
)
