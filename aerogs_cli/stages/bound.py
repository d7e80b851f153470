"""``bound``: per-cluster uncertainty bounds, both formulations, and held-out coverage -> bounds.h5."""

from __future__ import annotations

import numpy as np

from ..artifacts import Dataset
from ..pipeline import Context, StageOutput, StageSpec, register

A_UNITS = {"paper": "m/s^2 | rad/s^2", "normalized": "sqrt(kg) m/s^2"}


def _stats(x: np.ndarray) -> str:
    return f"{x.min():.3g} / {np.median(x):.3g} / {x.max():.3g}"


def build(ctx: Context) -> StageOutput:
    # heavy imports here, so that `aerogs --help` and `status` start fast
    from ..bounds import local_bounds
    from ..control.scheduler import ScheduleLookup
    from ..coverage import coverage
    from ..plots import uncertainty_figure
    cfg, b = ctx.cfg, ctx.cfg.bound
    s, c = ctx.input("sample"), ctx.input("cluster")
    gravity_online = b.bias == "gravity"
    N_b = s["N"] - s["G"] if gravity_online else s["N"]
    N_hat_b = c["N_hat_velocity"] if gravity_online else c["N_hat"]
    labels = c["labels"]
    K = len(c["counts"])
    ctx.report("bound", 0, 3)
    lb = local_bounds(s["M"], N_b, labels, c["M_hat"], N_hat_b, percentile=b.percentile, nominal=b.nominal)
    ctx.report("bound", 1, 3)
    # one global model (K = 1) for comparison
    zeros = np.zeros(len(labels), dtype=np.int64)
    g1 = local_bounds(
        s["M"], N_b, zeros, s["M"].mean(axis=0)[None], N_b.mean(axis=0)[None], percentile=b.percentile, nominal=b.nominal
    )
    ctx.report("bound", 2, 3)
    gm, ga = lb.gamma(b.formulation)
    low, high = np.asarray(s.attrs["schedule_low"], float), np.asarray(s.attrs["schedule_high"], float)
    sc = cfg.scheduler
    lookups = {
        name: ScheduleLookup(
            low, high, c["schedule_centroids"], sc.weights, lookup=name, k=1,
            samples_schedule=s["schedule"], labels=labels,
        )
        for name in ("centroids", "samples")
    }  # fmt: skip
    covs = coverage(
        cfg.model,
        cfg.sample,
        low,
        high,
        lookups,
        c["M_hat"],
        N_hat_b,
        lb.nominal_scale,
        gm,
        ga,
        formulation=b.formulation,
        bias=b.bias,
        n=b.coverage_samples,
        seed=b.coverage_seed,
    )
    ctx.report("bound", 3, 3)
    cov = covs[sc.lookup]
    au = A_UNITS[b.formulation]
    datasets = {
        "nominal_scale": Dataset(lb.nominal_scale, "1", f"scale of the member-mean M_hat ({b.nominal})"),
        "gamma_m": Dataset(gm, "1", f"multiplicative bound, driving formulation ({b.formulation})"),
        "gamma_a": Dataset(ga, au, f"additive bound, driving formulation ({b.formulation})"),
        "gamma_m_paper": Dataset(lb.gamma_m_paper, "1", "||M^-1 M_hat - I||_2 percentile"),
        "gamma_a_paper": Dataset(lb.gamma_a_paper, A_UNITS["paper"], "||M^-1 (N_hat - N)||_2 percentile"),
        "gamma_m_normalized": Dataset(lb.gamma_m_normalized, "1", "||R M^-1 R - I||_2 percentile"),
        "gamma_a_normalized": Dataset(lb.gamma_a_normalized, A_UNITS["normalized"], "||R M^-1 (N_hat - N)||_2 percentile"),
        "global/gamma_m_paper": Dataset(g1.gamma_m_paper, "1", "one global model (K = 1)"),
        "global/gamma_a_paper": Dataset(g1.gamma_a_paper, A_UNITS["paper"], "one global model (K = 1)"),
        "global/gamma_m_normalized": Dataset(g1.gamma_m_normalized, "1", "one global model (K = 1)"),
        "global/gamma_a_normalized": Dataset(g1.gamma_a_normalized, A_UNITS["normalized"], "one global model (K = 1)"),
        "coverage/schedule": Dataset(cov.schedule, "SI", "fresh held-out schedule vectors"),
    }
    for name, cv in covs.items():
        how = "nearest schedule centroid" if name == "centroids" else "nearest training sample's cluster"
        datasets.update({
            f"coverage/{name}/cluster": Dataset(cv.cluster, "1", f"assigned cluster: {how}"),
            f"coverage/{name}/delta_m": Dataset(cv.dm, "1", "actual ||Delta_m||_2 (driving formulation)"),
            f"coverage/{name}/delta_a": Dataset(cv.da, au, "actual ||Delta_a||_2 (driving formulation)"),
            f"coverage/{name}/exceeded_m": Dataset(cv.exceeded_m, "1", "delta_m above the cluster's gamma_m"),
            f"coverage/{name}/exceeded_a": Dataset(cv.exceeded_a, "1", "delta_a above the cluster's gamma_a"),
        })  # fmt: skip
    n_cert = int((gm < 1.0).sum())
    attrs = {
        "percentile": b.percentile,
        "formulation": b.formulation,
        "bias": b.bias,
        "nominal": b.nominal,
        "n_certifiable": n_cert,
        "coverage_samples": b.coverage_samples,
        "coverage_lookup": sc.lookup,
        "coverage_exceed_m": cov.fraction_m,
        "coverage_exceed_a": cov.fraction_a,
        "coverage_exceed_any": cov.fraction_any,
    }
    for name, cv in covs.items():
        attrs[f"coverage_exceed_m_{name}"] = cv.fraction_m
        attrs[f"coverage_exceed_a_{name}"] = cv.fraction_a
    other = "paper" if b.formulation == "normalized" else "normalized"
    go_m, go_a = lb.gamma(other)
    summary = [
        ("formulation / bias / nominal", f"{b.formulation} / {b.bias} / {b.nominal}"),
        ("gamma_m min / median / max", _stats(gm)),
        (f"gamma_a min / median / max [{au}]", _stats(ga)),
        ("clusters with gamma_m < 1 (certifiable at all)", f"{n_cert} of {K}"),
        (f"{other} formulation: gamma_m min / median / max", _stats(go_m)),
        (f"{other}: gamma_a min / median / max", _stats(go_a)),
        ("one global model (K = 1): gamma_m / gamma_a", f"{g1.gamma(b.formulation)[0][0]:.3g} / {g1.gamma(b.formulation)[1][0]:.3g}"),
    ]
    for name, cv in covs.items():
        mark = " (scheduler)" if name == sc.lookup else ""
        summary.append((
            f"held-out above bound, {name} lookup{mark} (n = {b.coverage_samples})",
            f"gamma_m {100 * cv.fraction_m:.1f} %, gamma_a {100 * cv.fraction_a:.1f} %, either {100 * cv.fraction_any:.1f} %",
        ))  # fmt: skip
    figures = {"uncertainty.png": lambda p: uncertainty_figure(p, gm, ga, b.formulation, au, b.percentile)}
    return StageOutput(datasets=datasets, attrs=attrs, seed=b.coverage_seed, summary=summary, figures=figures)


SPEC = register(
    StageSpec(
        name="bound",
        sections=(
            "bound.formulation",
            "bound.bias",
            "bound.nominal",
            "bound.percentile",
            "bound.coverage_samples",
            "bound.coverage_seed",
            "model",
            "sample",
            "scheduler.weights",
            "scheduler.lookup",
        ),
        inputs=lambda cfg: ("sample", "cluster"),
        build=build,
        description="per-cluster gamma_m, gamma_a (both formulations), held-out coverage",
    )
)
