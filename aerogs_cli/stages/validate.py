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
    cfg, v, t = ctx.cfg, ctx.cfg.validation, ctx.cfg.tune
    s, c, b, g = (ctx.input(x) for x in ("sample", "cluster", "bound", "tune"))
    gm, ga = b["gamma_m"], b["gamma_a"]
    e_tol = float(g.attrs["e_tol"])
    db = dense_beta(g["Kp"], g["Kd"], float(g.attrs["T"]), gm, ga / e_tol, n_grid=t.n_grid, n_res=t.n_resonance,
                    n_peaks=t.n_peaks, w_min=t.w_min, w_max=t.w_max, dense_factor=v.dense_factor,
                    n_critical=v.n_critical, progress=ctx.report, executor=ctx.executor,
                    n_jobs=v.n_jobs)  # fmt: skip
    from ..design.formulations import formulation

    au = formulation(str(b.attrs["formulation"])).a_units
    # envelope coverage on fresh test states, with the scheduler's own lookup and blend
    sc = cfg.scheduler
    gravity_online = str(b.attrs["bias"]) == "gravity"
    built = design_of(s, c, b, g).controller("scheduled", cfg)
    law = built.controller
    states = envelope_states(cfg.envelope, v.envelope_samples, v.envelope_seed)
    grid = dict(w_min=t.w_min, w_max=t.w_max, n_grid=t.n_grid, n_res=t.n_resonance, n_peaks=t.n_peaks)
    cov = envelope_coverage(cfg.model, states, law.lookup, law.design, c["M_hat"],
                            c["N_hat_velocity"] if gravity_online else c["N_hat"], b["nominal_scale"], gm, ga,
                            g["Kp"], g["Kd"], T=float(g.attrs["T"]), e_tol=e_tol, grid=grid, progress=ctx.report,
                            executor=ctx.executor, n_jobs=v.n_jobs)  # fmt: skip
    # closed-loop Monte Carlo with the scheduled controller
    scenarios = mc_scenarios(cfg, v.mc_scenarios, v.mc_duration, v.mc_seed)
    mc = monte_carlo(cfg, built, scenarios, n_jobs=v.n_jobs, progress=ctx.report, executor=ctx.executor)

    beta_t = g["beta"]
    rep = verdict(v, beta_t, db, cov, mc, n_under_calibrated=int(b.attrs.get("n_under_calibrated", 0)))
    passed, reasons = rep.passed, list(rep.reasons)
    jmax, bmax, satmax = rep.mc_max_joint_error, rep.mc_max_body_error, rep.mc_max_saturated_fraction

    datasets = {
        "beta_dense": Dataset(db.beta_dense, "1", "beta on the 10x grid, max of closed form and general routine"),
        "beta_tune": Dataset(beta_t, "1", "beta recorded by tune"),
        "mu_closed_dense": Dataset(db.mu_closed, "1", "closed-form mu peak on the dense grid"),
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
        "envelope/weights": Dataset(cov.weights, "1", "the scheduler's blend weights"),
        "envelope/delta_m": Dataset(cov.delta_m, "1", "actual ||Delta_m|| against the top-1 cluster"),
        "envelope/delta_a": Dataset(cov.delta_a, au, "actual ||Delta_a|| against the top-1 cluster"),
        "envelope/inside": Dataset(cov.inside, "1", "both inside the top-1 cluster's bounds"),
        "envelope/mu_actual": Dataset(cov.mu_actual, "1", "peak mu of the top-1 loop at the actual error sizes"),
        "envelope/delta_m_blend": Dataset(cov.delta_m_blend, "1", "actual ||Delta_m|| of the blended nominal"),
        "envelope/delta_a_blend": Dataset(cov.delta_a_blend, au, "actual ||Delta_a|| of the blended nominal"),
        "envelope/mu_blend": Dataset(cov.mu_blend, "1", "upper bound on the peak mu of the blended loop at its actual error sizes"),
        "mc/rmse": Dataset(mc.rmse, "m, rad", "per-run RMSE per coordinate (NaN if diverged)"),
        "mc/max_error": Dataset(mc.max_error, "m, rad", "per-run max |error|"),
        "mc/diverged": Dataset(mc.diverged, "1", "run diverged"),
        "mc/diverged_at": Dataset(mc.diverged_at, "s", "divergence time (NaN if none)"),
        "mc/saturated_time": Dataset(mc.saturated_time, "s", "time at an actuator limit"),
        "mc/payload": Dataset(mc.payload, "kg, m, m, m", "payload before and after the mid-run switch"),
        "mc/amplitude": Dataset(mc.amplitude, "rad", "joint sine amplitudes"),
        "mc/frequency": Dataset(mc.frequency, "rad/s", "joint sine frequencies"),
        "mc/phase": Dataset(mc.phase, "rad", "joint sine phases"),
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
    }
    summary = [
        ("dense beta min (general routine agrees)", f"{rep.beta_dense_min:.4g} (max rel. diff to tune {100 * rep.beta_max_rel_diff:.3f} %)"),
        ("general mu routine: max (upper - lower)", f"{np.max(db.ssv_upper - db.ssv_lower):.2e}"),
        (f"envelope coverage ({v.envelope_samples:,} test states, {sc.lookup} lookup)",
         f"inside both bounds {100 * cov.coverage_inside:.2f} %; mu < 1 at actual sizes: top-1 {100 * cov.coverage_mu:.2f} %, blended {100 * cov.coverage_mu_blend:.2f} %"),
        ("Monte Carlo runs / diverged", f"{v.mc_scenarios} / {rep.mc_diverged}"),
        ("MC joint RMSE p50 / p95 [rad]", f"{pct(mc.rmse[:, 4:6], 50):.4g} / {pct(mc.rmse[:, 4:6], 95):.4g}"),
        ("MC max joint / body error", f"{jmax:.4g} rad / {bmax:.4g}"),
        ("MC max saturated fraction", f"{100 * satmax:.2f} %"),
        ("result", "PASSED" if passed else "FAILED: " + "; ".join(reasons)),
    ]  # fmt: skip
    report = _report(summary, mc, cov)
    figures = {
        "validation.png": lambda p: validation_figure(p, beta_t, db.beta_dense, mc.rmse, mc.max_error),
        "validation.md": lambda p: p.write_text(report),
    }
    return StageOutput(datasets=datasets, attrs=attrs, seed=v.mc_seed, summary=summary,
                       failures=[] if passed else reasons, figures=figures)  # fmt: skip


def _cell(text) -> str:
    """A Markdown table cell: a literal | would end the cell."""
    return str(text).replace("|", "\\|")


def _report(summary, mc, cov) -> str:
    from ..simulation import COORDS

    lines = ["# aerogs validation report", "", "| check | result |", "|---|---|"]
    lines += [f"| {_cell(k)} | {_cell(v)} |" for k, v in summary]
    lines += ["", "## Monte Carlo tracking error per coordinate (finished runs)", "",
              "| coordinate | unit | RMSE p50 | RMSE p95 | largest abs. error |", "|---|---|---|---|---|"]  # fmt: skip
    ok = ~mc.diverged
    for j, name in enumerate(COORDS):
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
            "tune.n_grid",
            "tune.n_resonance",
            "tune.n_peaks",
            "tune.w_min",
            "tune.w_max",
        ),
        ignore=("validation.n_jobs", "scheduler.n_candidates"),
        inputs=("sample", "cluster", "bound", "tune"),
        build=build,
        required_datasets=("beta_dense",),
        required_attrs=("passed",),
        outputs=("validation.png", "validation.md"),
        description="dense-grid beta with the general mu routine, held-out coverage, Monte Carlo",
    )
)
