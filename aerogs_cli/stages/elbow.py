"""``elbow``: SSE over a K sweep, the elbow and the certifiable K -> elbow.h5, elbow.png."""

from __future__ import annotations

from ..artifacts import Dataset
from ..pipeline import Context, StageOutput, StageSpec, register


def build(ctx: Context) -> StageOutput:
    # heavy imports here, so that `aerogs --help` and `status` start fast
    from ..design.clustering import sample_features
    from ..design.ksweep import elbow_sweep
    from ..plots.figures import elbow_figure
    cfg = ctx.cfg
    s = ctx.input("sample")
    X, _ = sample_features(s["M"], s["N"], s["G"], kind=cfg.cluster.features, w_n=cfg.cluster.w_n, bias=cfg.bound.bias)
    e = cfg.elbow
    r = elbow_sweep(
        X,
        s["M"],
        e.k_values,
        seed=e.seed,
        method=e.method,
        n_init=e.n_init,
        batch_size=e.batch_size,
        formulation=cfg.bound.formulation,
        percentile=cfg.bound.percentile,
        nominal=cfg.bound.nominal,
        gamma_m_target=cfg.bound.gamma_m_target,
        rule=e.rule,
        n_jobs=e.n_jobs,
        progress=ctx.report,
        executor=ctx.executor,
    )
    datasets = {
        "k": Dataset(r.k, "1", "swept numbers of clusters"),
        "sse": Dataset(r.sse, "1", "within-cluster sum of squares of the standardised features"),
        "gamma_m_max": Dataset(r.gamma_m_max, "1", f"largest cluster gamma_m ({cfg.bound.formulation})"),
        "gamma_m_median": Dataset(r.gamma_m_median, "1", f"median cluster gamma_m ({cfg.bound.formulation})"),
    }
    attrs = {
        "chosen_k": r.chosen_k,
        "rule": e.rule,
        "certifiable_k": r.certifiable_k,
        "gamma_m_target": cfg.bound.gamma_m_target,
        "method": e.method,
        "features": cfg.cluster.features,
    }
    cert = str(r.certifiable_k) if r.certifiable_k > 0 else f"none up to K = {r.k[-1]}"
    summary = [
        ("K swept", f"{r.k[0]}..{r.k[-1]} ({len(r.k)} values, {e.method})"),
        (f"elbow ({e.rule})", str(r.chosen_k)),
        (f"certifiable K (max gamma_m < {cfg.bound.gamma_m_target} here and at every larger K)", cert),
        ("largest gamma_m at the last K", f"{r.gamma_m_max[-1]:.3f}"),
    ]
    # the figure shows what the sweep found; the K that cluster uses is cluster's (its summary
    # compares it with the elbow's): marking it here would make elbow.png depend on cluster.k
    figures = {
        "elbow.png": lambda p: elbow_figure(
            p, r.k, r.sse, r.chosen_k, r.certifiable_k, r.gamma_m_max, cfg.bound.gamma_m_target, e.rule
        )
    }
    return StageOutput(datasets=datasets, attrs=attrs, seed=e.seed, summary=summary, figures=figures)


SPEC = register(
    StageSpec(
        name="elbow",
        filename="elbow.h5",
        sections=(
            "elbow",
            "cluster.features",
            "cluster.w_n",
            "bound.bias",
            "bound.formulation",
            "bound.percentile",
            "bound.nominal",
            "bound.gamma_m_target",
        ),
        ignore=("elbow.n_jobs",),
        inputs=("sample",),
        build=build,
        required_datasets=("k", "sse"),
        required_attrs=("chosen_k", "rule"),
        outputs=("elbow.png",),
        description="K sweep: SSE(K), elbow, certifiable K",
    )
)
