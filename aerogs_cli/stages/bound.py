"""``bound``: training bounds (every formulation), calibration on held-out states -> bounds.h5."""

from __future__ import annotations

import numpy as np

from ..artifacts import Dataset
from ..design.formulations import FORMULATIONS, bias_model, formulation
from ..pipeline import Context, StageOutput, StageSpec, register


def _stats(x: np.ndarray) -> str:
    return f"{x.min():.3g} / {np.median(x):.3g} / {x.max():.3g}"


def build(ctx: Context) -> StageOutput:
    # heavy imports here, so that `aerogs --help` and `status` start fast
    from ..design.bounds import VelocityBox, local_bounds
    from ..design.calibration import calibrate
    from ..design.scheduler import ScheduleLookup
    from ..validation.coverage import calibration_scores, centering_states
    from ..plots.figures import uncertainty_figure

    cfg, b = ctx.cfg, ctx.cfg.bound
    s, c = ctx.input("sample"), ctx.input("cluster")
    bias, form = bias_model(b.bias), formulation(b.formulation)
    gravity_online = bias.gravity_online
    N_b = bias.member_bias(s["N_center"], s["G"])
    N_hat_b = bias.nominal_bias(c["N_hat"], c["N_hat_velocity"])
    labels = c["labels"]
    K = len(c["counts"])
    box_mode = str(s.attrs["velocity"]) == "box"
    from ..airframe import airframe
    from ..design.schedule import bind_envelope

    af = airframe(cfg)
    env = bind_envelope(cfg.envelope, af)
    box = VelocityBox(af, s["q"], s["payload"], tuple(env.rates)) if box_mode else None
    ctx.report("bound", 0, 3)
    # the states are put on clusters by the scheduler's own lookup (its top-1 cluster: the
    # blend's eps and the sample vote's n_candidates play no part)
    sc = cfg.scheduler
    low, high = np.asarray(s.attrs["schedule_low"], float), np.asarray(s.attrs["schedule_high"], float)
    lookup = ScheduleLookup(low, high, c["schedule_centroids"], sc.weights, lookup=sc.lookup, k=1, eps=sc.eps,
                            samples_schedule=s["schedule"], labels=labels, n_candidates=sc.n_candidates)  # fmt: skip
    zeros = np.zeros(len(labels), dtype=np.int64)
    M_glob, N_glob = s["M"].mean(axis=0)[None], N_b.mean(axis=0)[None]
    cen = cen1 = None
    pc = 100.0 * (1.0 - b.alpha / 2.0)  # the tail the calibration measures (each block at alpha / 2)
    if b.nominal == "envelope":  # fresh states centre the nominal scale with the members
        draw = dict(model=af, envelope=env, batch=b.calibration_batch, seed=b.calibration_seed,
                    executor=ctx.executor, n_jobs=b.n_jobs)  # fmt: skip
        cen, cen1 = centering_states(b.centering_states, nominals=((lookup, c["M_hat"]), (None, M_glob)), **draw)
    lb = local_bounds(s["M"], N_b, labels, c["M_hat"], N_hat_b, percentile=b.percentile, nominal=b.nominal, box=box,
                      centering=cen, centering_percentile=pc)  # fmt: skip
    ctx.report("bound", 1, 3)
    # one global model (K = 1) for comparison
    g1 = local_bounds(s["M"], N_b, zeros, M_glob, N_glob, percentile=b.percentile, nominal=b.nominal, box=box,
                      centering=cen1, centering_percentile=pc)  # fmt: skip
    ctx.report("bound", 2, 3)
    gm_t, ga_t = lb.gamma(b.formulation)
    gm1_t, ga1_t = g1.gamma(b.formulation)

    # calibration on held-out envelope states (a seed stream apart from the centering states)
    levels = dict(alpha=b.alpha, delta=b.delta, batch=b.calibration_batch, max_states=b.calibration_max)
    common = dict(model=af, envelope=env, batch=b.calibration_batch, seed=b.calibration_seed,
                  formulation=b.formulation, gravity_online=gravity_online)  # fmt: skip
    run = dict(executor=ctx.executor, n_jobs=b.n_jobs, **levels)
    clusters = dict(common, lookup=lookup, M_hat=c["M_hat"], N_hat_b=N_hat_b, nominal_scale=lb.nominal_scale,
                    gamma_m=gm_t, gamma_a=ga_t)  # fmt: skip
    one_model = dict(common, lookup=None, M_hat=M_glob, N_hat_b=N_glob, nominal_scale=g1.nominal_scale,
                     gamma_m=gm1_t, gamma_a=ga1_t)  # fmt: skip
    cal = calibrate(calibration_scores, K, progress=ctx.report, shared=clusters, **run)
    cal1 = calibrate(calibration_scores, 1, shared=one_model, **run)
    ctx.report("bound", 3, 3)
    gm, ga = gm_t * cal.m.factor, ga_t * cal.a.factor
    gm1, ga1 = gm1_t * cal1.m.factor, ga1_t * cal1.a.factor
    au = form.a_units
    what = "bound over the whole velocity box" if box_mode else "percentile over members"
    datasets = {
        "nominal_scale": Dataset(lb.nominal_scale, "1", f"scale of the member-mean M_hat ({b.nominal})"),
        "gamma_m": Dataset(gm, "1", f"calibrated multiplicative bound, driving formulation ({b.formulation})"),
        "gamma_a": Dataset(ga, au, f"calibrated additive bound, driving formulation ({b.formulation})"),
        "gamma_m_train": Dataset(gm_t, "1", f"training {b.percentile:g}th percentile of ||Delta_m|| ({b.formulation})"),
        "gamma_a_train": Dataset(ga_t, au, f"training {b.percentile:g}th percentile of the {what} ({b.formulation})"),
        "calibration/factor_m": Dataset(cal.m.factor, "1", "calibrated gamma_m / training gamma_m"),
        "calibration/factor_a": Dataset(cal.a.factor, "1", "calibrated gamma_a / training gamma_a"),
        "calibration/count": Dataset(cal.m.count, "1", "calibration states the scheduler assigned to each cluster"),
        "calibration/rank_m": Dataset(cal.m.rank, "1", "order statistic used, multiplicative block (0: under-calibrated)"),
        "calibration/rank_a": Dataset(cal.a.rank, "1", "order statistic used, additive block (0: under-calibrated)"),
        "global/M_hat": Dataset(M_glob, "kg | kg m | kg m^2", "one global model (K = 1): member mean of M"),
        "global/N_hat": Dataset(N_glob, "N | N m", "one global model: member mean of the bias (driving bias model)"),
        "global/nominal_scale": Dataset(g1.nominal_scale, "1", "one global model: nominal scale"),
        "global/gamma_m": Dataset(gm1, "1", "one global model: calibrated gamma_m"),
        "global/gamma_a": Dataset(ga1, au, "one global model: calibrated gamma_a"),
    }
    for f in FORMULATIONS.values():
        datasets[f"gamma_m_{f.name}"] = Dataset(lb.gamma_m[f.name], "1", f"training percentile of {f.dm_text}")
        datasets[f"gamma_a_{f.name}"] = Dataset(lb.gamma_a[f.name], f.a_units, f"training percentile of {f.da_text}")
        datasets[f"global/gamma_m_{f.name}"] = Dataset(g1.gamma_m[f.name], "1", "one global model (K = 1), training")
        datasets[f"global/gamma_a_{f.name}"] = Dataset(g1.gamma_a[f.name], f.a_units, "one global model (K = 1), training")
    n_cert = int((gm < 1.0).sum())
    n_under = len(cal.under_calibrated)
    attrs = {
        "percentile": b.percentile,
        "formulation": b.formulation,
        "bias": b.bias,
        "nominal": b.nominal,
        "centering_states": 0 if cen is None else len(cen[0]),
        "velocity": "box" if box_mode else "vectors",
        "n_certifiable": n_cert,
        "alpha": b.alpha,
        "delta": b.delta,
        "calibration_states": cal.n_states,
        "calibration_required": cal.n_required,
        "calibration_lookup": sc.lookup,
        "calibration_seed": b.calibration_seed,
        "n_under_calibrated": n_under,
    }
    summary = [
        ("formulation / bias / nominal", f"{b.formulation} / {b.bias} / {b.nominal}"),
        ("velocities", "whole envelope box, by construction" if box_mode else "sampled vectors (paper)"),
        ("training gamma_m min / median / max", _stats(gm_t)),
        (f"training gamma_a min / median / max [{au}]", _stats(ga_t)),
        (f"calibration states ({sc.lookup} lookup)", f"{cal.n_states:,}; per cluster {cal.m.count.min()} .. {cal.m.count.max()} (need {cal.n_required})"),
        ("calibration factor m / a, median / max", f"{np.median(cal.m.factor):.3g} / {cal.m.factor.max():.3g}, {np.median(cal.a.factor):.3g} / {cal.a.factor.max():.3g}"),
        ("calibrated gamma_m min / median / max", _stats(gm)),
        (f"calibrated gamma_a min / median / max [{au}]", _stats(ga)),
        ("guarantee", f"confidence {1 - b.delta:g}: >= {100 * (1 - b.alpha):g} % of each cluster's states inside both bounds"),
        ("under-calibrated clusters", str(n_under)),
        ("clusters with calibrated gamma_m < 1 (certifiable at all)", f"{n_cert} of {K}"),
        *((f"{o} formulation (training): gamma_m min / median / max", _stats(lb.gamma_m[o])) for o in FORMULATIONS if o != b.formulation),
        ("one global model (K = 1): calibrated gamma_m / gamma_a", f"{gm1[0]:.3g} / {ga1[0]:.3g}"),
    ]  # fmt: skip
    figures = {"uncertainty.png": lambda p: uncertainty_figure(p, gm, ga, b.formulation, au, b.percentile, alpha=b.alpha,
                                                               delta=b.delta, gamma_m_train=gm_t, gamma_a_train=ga_t)}  # fmt: skip
    return StageOutput(datasets=datasets, attrs=attrs, seed=b.calibration_seed, summary=summary, figures=figures)


SPEC = register(
    StageSpec(
        name="bound",
        filename="bounds.h5",
        sections=(
            "bound.formulation",
            "bound.bias",
            "bound.nominal",
            "bound.centering_states",
            "bound.percentile",
            "bound.alpha",
            "bound.delta",
            "bound.calibration_seed",
            "bound.calibration_batch",
            "bound.calibration_max",
            "model",
            "airframe",
            "envelope",
            "scheduler.weights",
            "scheduler.lookup",
        ),
        # how many batches are scored at once, and the blend's eps and the sample vote's
        # candidates of a top-1 assignment: never the result
        ignore=("bound.n_jobs", "scheduler.eps", "scheduler.n_candidates"),
        inputs=("sample", "cluster"),
        build=build,
        # every registered formulation's (aerogs_cli.design.formulations) is stored; these two are the schema's
        required_datasets=("nominal_scale", "gamma_m", "gamma_a", "gamma_m_paper", "gamma_a_paper",
                           "gamma_m_normalized", "gamma_a_normalized"),
        required_attrs=("percentile", "formulation", "bias", "nominal"),
        outputs=("uncertainty.png",),
        description="per-cluster uncertainty bounds and held-out coverage",
    )
)
