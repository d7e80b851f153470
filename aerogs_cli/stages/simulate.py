"""``simulate``: the scheduled controller (or a comparison) on the true plant -> simulation.h5."""

from __future__ import annotations

import csv
import io
from typing import TYPE_CHECKING

from ..artifacts import Dataset
from ..core.registry import CONTROLLERS
from ..laws.registry import engine_for
from ..validation.envelope import NAMES, UNITS
from ..pipeline import Context, StageOutput, StageSpec, register

if TYPE_CHECKING:
    from ..simulation import RunMetrics


def _run(ctx: Context, name: str):
    from ..design.folder import design_of
    from ..simulation import run_metrics, simulate

    cfg = ctx.cfg
    # the design's artifacts alone give the law (bias, formulation, T); cfg the flight-time choices
    design = design_of(*(ctx.input(s) for s in ("sample", "cluster", "bound", "tune")))
    bc = design.controller(name, cfg)
    # a law built without the design's filter constant flies with the design's
    T = bc.T if bc.T is not None else design.T
    from ..airframe import airframe

    # the engine the law declares it runs on (a plugin without C code: the Python one)
    engine = engine_for(name, cfg.simulate.engine)
    if engine != cfg.simulate.engine:
        ctx.warn(f"controller {name!r} runs on the {engine} engine (it declares no {cfg.simulate.engine} one)")
    res = simulate(airframe(cfg), bc.controller, cfg.scenario, cfg.simulate, k=max(bc.k, 1), T=T, progress=ctx.report,
                   engine=engine)  # fmt: skip
    return bc, res, run_metrics(res)


def _flown(ctx: Context, name: str, bc, res, dt: float):
    """Flown-state coverage of a law over the design's clusters: per step, is the true model
    error inside both calibrated bounds of the cluster used (None for other laws)?"""
    if bc.k == 0 or not CONTROLLERS[name].switching:
        return None
    from ..design.folder import design_of
    from ..validation.coverage import flown_bounds, flown_inside, longest_run

    design = design_of(*(ctx.input(s) for s in ("sample", "cluster", "bound", "tune")))
    inside = flown_inside(flown_bounds(design), res.q, res.qd, res.payload, res.neighbors[:, 0])
    return dict(inside=inside, fraction=float(inside.mean()), longest_s=longest_run(~inside) * dt)


def thrust_deviation_rms(res, model) -> float:
    """RMS of the collective thrust's deviation from hover of the whole vehicle, N.

    The mean of ``u'u`` is dominated by the hover thrust (about 3,300 N^2 for every
    controller); what separates controllers is how far they move the thrust away from
    ``m_total g`` (UAV, links and the payload held at each step).
    """
    import numpy as np

    from ..airframe import as_airframe

    af = as_airframe(model)
    m_total = af.total_mass() + res.payload[:, 0]
    return float(np.sqrt(np.mean((res.u[:, 0] - m_total * af.g) ** 2)))


def comparison_rows(results: dict[str, RunMetrics | str], extras: dict[str, dict] | None = None) -> list[dict]:
    """One row per controller: metrics, or the divergence message.

    ``extras[name]`` adds values per controller: ``thrust_dev_rms`` (N) and
    ``scheduled`` (whether cluster switches apply; they do not to one global model or
    to computed torque, whose rows show "-").
    """
    from ..simulation import COORDS

    rows = []
    for name, m in results.items():
        row = {"controller": name}
        if isinstance(m, str):
            row["status"] = m
        else:
            ex = (extras or {}).get(name, {})
            switching = ex.get("scheduled", True)
            row["status"] = "ok"
            row.update({f"rmse_{c}": m.rmse[j] for j, c in enumerate(COORDS)})
            row.update({f"max_{c}": m.max_error[j] for j, c in enumerate(COORDS)})
            row.update(
                effort=m.effort, thrust_dev_rms=ex.get("thrust_dev_rms", float("nan")),
                total_variation=m.total_variation, saturated_s=m.saturated_time,
                compute_us=m.compute_us, switches=m.switches if switching else "-",
                unique_clusters=m.unique_clusters if switching else "-",
                peak_thrust=m.peak_thrust, peak_joint_torque=m.peak_joint_torque,
            )  # fmt: skip
        rows.append(row)
    return rows


def comparison_csv(rows: list[dict]) -> str:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def comparison_markdown(rows: list[dict]) -> str:
    head = ["controller", "eps1 RMSE [rad]", "eps2 RMSE [rad]", "z RMSE [m]", "max attitude err [rad]",
            "thrust deviation from hover, RMS [N]", "total variation of u [N/s, N m/s]", "saturated [s]",
            "compute [us/step]", "top-1 switches", "unique clusters"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["status"] != "ok":
            lines.append(f"| {r['controller']} | {r['status']} |" + " |" * (len(head) - 2))
            continue
        att = max(r["max_phi"], r["max_theta"], r["max_psi"])
        cells = [r["controller"], f"{r['rmse_eps1']:.4g}", f"{r['rmse_eps2']:.4g}", f"{r['rmse_z']:.3g}", f"{att:.3g}",
                 f"{r['thrust_dev_rms']:.3g}", f"{r['total_variation']:.4g}", f"{r['saturated_s']:.3g}",
                 f"{r['compute_us']:.3g}", str(r["switches"]), str(r["unique_clusters"])]  # fmt: skip
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def _declared_envelope(samples):
    """The ``[envelope]`` recorded in samples.h5 (the design's, in a mission)."""
    import json

    from ..core.config import EnvelopeConfig

    return EnvelopeConfig.model_validate(json.loads(samples.attrs["config_json"])["envelope"])


def build(ctx: Context) -> StageOutput:
    # heavy imports here, so that `aerogs --help` and `status` start fast
    from ..core.errors import DivergenceError
    from ..plots.figures import clusters_figure, rmse_figure, tracking_figure
    from ..simulation import RunMetrics
    from ..simulation.scenario import payload_switch_times
    import numpy as np

    from ..design.sampling import schedule_vector
    from ..validation.envelope import describe, design_envelope, time_outside, waypoint_overshoots
    from ..core.errors import InputError
    from ..simulation.scenario import payload_at, reference

    cfg, sim = ctx.cfg, ctx.cfg.simulate
    # the envelope the design covers (declared in the config that made samples.h5), checked
    # on the reference before flying
    env = design_envelope(_declared_envelope(ctx.input("sample")))
    dt = 1.0 / sim.control_rate
    t_ref = np.arange(int(round(cfg.scenario.duration * sim.control_rate))) * dt
    q_r, qd_r, _ = reference(cfg.scenario, t_ref)
    sched_ref = schedule_vector(q_r, qd_r, payload_at(cfg.scenario, t_ref))
    out_ref = time_outside(env, sched_ref, dt)
    for text in waypoint_overshoots(cfg.scenario):
        ctx.warn(text)
    if out_ref.any():
        text = f"the scenario leaves the envelope the design covers ({env.source}): {describe(env, sched_ref, dt)}"
        if sim.strict_envelope:
            raise InputError(text + " (--strict-envelope)")
        ctx.warn(text + "; the design's bounds and certificate do not cover it")
    primary = sim.controller
    bc, res, m = _run(ctx, primary)
    compared: dict[str, RunMetrics | str] = {primary: m}
    extras = {primary: {"thrust_dev_rms": thrust_deviation_rms(res, cfg.model), "scheduled": CONTROLLERS[primary].switching}}
    if sim.comparison:
        for name in sim.compare:
            if name == primary:
                continue
            try:
                bc_i, res_i, compared[name] = _run(ctx, name)
                extras[name] = {"thrust_dev_rms": thrust_deviation_rms(res_i, cfg.model),
                                "scheduled": CONTROLLERS[name].switching}  # fmt: skip
            except DivergenceError as exc:
                compared[name] = f"diverged at t = {exc.time:.2f} s"
    # the flown states, against the declared box widened by the configured margin (default 0)
    margin = sim.envelope_margin
    sched_flown = schedule_vector(res.q, res.qd, res.payload)
    out_flown = time_outside(env, sched_flown, dt, margin=margin)
    if out_flown.any() and not out_ref.any():
        ctx.warn(f"the flown states leave the envelope the design covers: {describe(env, sched_flown, dt, margin)}")
    active = res.neighbors[:, 0]
    flown = _flown(ctx, primary, bc, res, dt)
    datasets = {
        "t": Dataset(res.t, "s", "control instants"),
        "q": Dataset(res.q, "m, rad", "true coordinates at t"),
        "qd": Dataset(res.qd, "m/s, rad/s", "true velocities at t"),
        "q_des": Dataset(res.q_des, "m, rad", "reference"),
        "qd_des": Dataset(res.qd_des, "m/s, rad/s", "reference velocity"),
        "u": Dataset(res.u, "N, N m", "inputs [T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2] as applied, held until the next row"),
        "Q": Dataset(res.Q, "N, N m", "generalised force B(q) u at t"),
        "disturbance": Dataset(res.disturbance, "N, N m", "external generalised force on [t_i, t_i+1)"),
        "payload": Dataset(res.payload, "kg, m, m, m", "true payload [m_p, a, b, c]"),
        "payload_declared": Dataset(res.payload_declared, "kg, m, m, m", "payload declared to the controller"),
        "rotor_thrust": Dataset(res.rotor_thrust, "N", "rotor thrusts, one column per rotor of the airframe (T1..T4 for the paper)"),
        "active_cluster": Dataset(active, "1", "top-1 cluster"),
        "neighbors": Dataset(res.neighbors, "1", "blended clusters, nearest first"),
        "weights": Dataset(res.weights, "1", "blending weights"),
        "saturated": Dataset(res.saturated, "1", "an actuator limit was active"),
        "compute_time": Dataset(res.compute_time, "s", "controller + actuation wall time per step", volatile=True),
        "rmse": Dataset(m.rmse, "m, rad", "RMSE per coordinate"),
        "max_error": Dataset(m.max_error, "m, rad", "max |error| per coordinate"),
        "envelope/low": Dataset(env.low, ", ".join(UNITS), "covered envelope, lower bound per schedule coordinate"),
        "envelope/high": Dataset(env.high, ", ".join(UNITS), "covered envelope, upper bound per schedule coordinate"),
        "envelope/time_outside_reference": Dataset(out_ref, "s", "time the reference spends outside, per schedule coordinate"),
        "envelope/time_outside": Dataset(out_flown, "s", f"time the flown states spend outside (a margin of {margin:g} of each range allowed)"),
    }
    if flown is not None:
        datasets["flown/inside"] = Dataset(flown["inside"], "1", "the true model error is inside both calibrated bounds of the cluster the law used (top-1), per step")
    rows = comparison_rows(compared, extras)
    for name, mm in compared.items():
        if not isinstance(mm, str):
            datasets[f"compare/{name}/rmse"] = Dataset(mm.rmse, "m, rad", f"RMSE per coordinate ({name})")
            datasets[f"compare/{name}/max_error"] = Dataset(mm.max_error, "m, rad", f"max error ({name})")
    has_clusters = bc.k > 0
    attrs = {
        "controller": primary,
        "controller_note": bc.note,
        "engine": res.engine,  # the engine that ran (the config's simulate.engine is what was asked)
        "switches": m.switches,
        "unique_clusters": m.unique_clusters,
        "compared": list(compared),
        "effort": m.effort,
        "total_variation": m.total_variation,
        "saturated_time": m.saturated_time,
        "compute_us_mean": m.compute_us,
        "peak_thrust": m.peak_thrust,
        "peak_joint_torque": m.peak_joint_torque,
        "comparison_csv": comparison_csv(rows),
        "thrust_deviation_rms": extras[primary]["thrust_dev_rms"],
        "envelope_source": env.source,
        "envelope_names": list(NAMES),
        "envelope_time_outside_reference": float(out_ref.max()),
        "envelope_time_outside": float(out_flown.max()),
    }
    if flown is not None:
        attrs["flown_inside_fraction"] = flown["fraction"]
        attrs["flown_longest_excursion_s"] = flown["longest_s"]
    summary = [
        ("controller", f"{primary}: {bc.note}"),
        ("RMSE z [m] / phi, theta, psi [rad]", f"{m.rmse[0]:.3g} / " + ", ".join(f"{v:.3g}" for v in m.rmse[1:4])),
        ("RMSE eps1 / eps2 [rad]", f"{m.rmse[4]:.4g} / {m.rmse[5]:.4g}"),
        ("top-1 switches / unique clusters", f"{m.switches} / {m.unique_clusters}" if has_clusters else "n/a"),
        ("peak rotor thrust / joint torque", f"{m.peak_thrust:.1f} N / {m.peak_joint_torque:.2f} N m"),
        ("saturated time", f"{m.saturated_time:.3f} s"),
        ("outside the design envelope (reference / flown)",
         "never" if not (out_ref.any() or out_flown.any()) else f"{out_ref.max():.3g} s / {out_flown.max():.3g} s"),
        ("controller compute time", f"{m.compute_us:.3g} us/step (mean, {res.engine} engine)"),
    ]
    if flown is not None:
        summary.append(("inside both bounds of the cluster used (flown)", f"{100 * flown['fraction']:.3f} % of the time; "
                        f"longest excursion {flown['longest_s']:.3g} s"))
    for name, mm in compared.items():
        if name != primary:
            summary.append((f"compare: {name}", mm if isinstance(mm, str) else
                            f"RMSE eps1/eps2 {mm.rmse[4]:.4g}/{mm.rmse[5]:.4g} rad, {mm.compute_us:.3g} us/step"))  # fmt: skip
    switch_times = payload_switch_times(cfg.scenario)
    payloads = [[e.mass, *e.dims] for e in cfg.scenario.payload]
    ok = {n: mm for n, mm in compared.items() if not isinstance(mm, str)}
    figures = {
        "tracking.png": lambda p: tracking_figure(p, res.t, res.q, res.q_des, switch_times, primary, payloads=payloads),
        "rmse.png": lambda p: rmse_figure(p, list(ok), [mm.rmse for mm in ok.values()]),
    }
    if has_clusters:
        s_art = ctx.input("sample")
        lo, hi = (np.asarray(s_art.attrs[k], float)[8] for k in ("schedule_low", "schedule_high"))
        cluster_mass = lo + ctx.input("cluster")["schedule_centroids"][:, 8] * (hi - lo)  # members' mean payload, kg
        figures["clusters.png"] = lambda p: clusters_figure(p, res.t, active, switch_times, m.switches, m.unique_clusters,
                                                            weights=res.weights, cluster_mass=cluster_mass,
                                                            payloads=res.payload)  # fmt: skip
    if len(compared) > 1:
        md = comparison_markdown(rows)
        figures["comparison.md"] = lambda p: p.write_text(md)
        figures["comparison.csv"] = lambda p: p.write_text(attrs["comparison_csv"])
    return StageOutput(datasets=datasets, attrs=attrs, seed=sim.noise_seed, summary=summary, figures=figures,
                       volatile_attrs=("compute_us_mean", "comparison_csv"))  # fmt: skip


SPEC = register(
    StageSpec(
        name="simulate",
        filename="simulation.h5",
        # the law's constants (bias model, formulation, gains, T) come from the design's
        # artifacts, not from [bound] or [tune]; strict_envelope changes no result (it only
        # refuses): kept out of the hash
        sections=("simulate", "scenario", "scheduler", "model", "airframe"),
        ignore=("scheduler.n_candidates", "simulate.strict_envelope"),
        inputs=("sample", "cluster", "bound", "tune"),
        # when both run, the certificate first: a failed validation stops `aerogs run` before the flight
        after=("validate",),
        build=build,
        required_datasets=("t", "q", "qd", "q_des", "u", "payload", "rotor_thrust", "active_cluster", "neighbors",
                           "weights", "rmse"),
        required_attrs=("controller", "switches", "unique_clusters"),
        description="closed-loop run of the paper scenario (and comparisons)",
        outputs=("tracking.png", "clusters.png", "rmse.png", "comparison.md", "comparison.csv"),
    )
)
