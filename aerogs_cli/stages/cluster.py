"""``cluster``: seeded K-Means and the clusters' nominal models -> clusters.h5."""

from __future__ import annotations

import numpy as np

from ..artifacts import Dataset
from ..pipeline import Context, StageOutput, StageSpec, register


def chosen_k(ctx: Context) -> int:
    k = ctx.cfg.cluster.k
    return int(ctx.input("elbow").attrs["chosen_k"]) if k == "elbow" else int(k)


def build(ctx: Context) -> StageOutput:
    # heavy imports here, so that `aerogs --help` and `status` start fast
    from ..design.clustering import fit_kmeans, group_mean, sample_features, schedule_normalise
    cfg, c = ctx.cfg, ctx.cfg.cluster
    s = ctx.input("sample")
    k = chosen_k(ctx)
    ctx.report("cluster", 0, 1)
    N = s["N_center"]  # the bias forces at the velocity box centre (N itself for vector sampling)
    X, scaler = sample_features(s["M"], N, s["G"], kind=c.features, w_n=c.w_n, bias=cfg.bound.bias)
    km = fit_kmeans(X, k, seed=c.seed, n_init=c.n_init, max_iter=c.max_iter, method="full")
    ctx.report("cluster", 1, 1)
    labels = km.labels
    low = np.asarray(s.attrs["schedule_low"], float)
    high = np.asarray(s.attrs["schedule_high"], float)
    z = schedule_normalise(s["schedule"], low, high)
    counts = np.bincount(labels, minlength=k)
    datasets = {
        "labels": Dataset(labels, "1", "cluster of each sample"),
        "centroids": Dataset(km.centroids, "1", "K-Means centroids in standardised feature space"),
        "feature_mean": Dataset(scaler.mean, "mixed", "feature standardisation: subtracted mean of kept columns"),
        "feature_scale": Dataset(scaler.scale, "mixed", "feature standardisation: divisor (std / block weight)"),
        "feature_keep": Dataset(scaler.keep, "1", "which of the 27 raw feature columns are kept"),
        "M_hat": Dataset(group_mean(s["M"], labels, k), "kg | kg m | kg m^2", "member mean of M"),
        "N_hat": Dataset(group_mean(N, labels, k), "N | N m", "member mean of N (at the velocity box centre)"),
        "N_hat_velocity": Dataset(group_mean(N - s["G"], labels, k), "N | N m", "member mean of N - G (at the velocity box centre)"),
        "schedule_centroids": Dataset(group_mean(z, labels, k), "1", "member mean of the [0,1]-normalised schedule vectors"),
        "counts": Dataset(counts, "1", "members per cluster"),
    }
    attrs = {"k": k, "sse": km.sse, "features": c.features, "w_n": c.w_n, "n_iter": km.n_iter}
    summary = [
        ("clusters", str(k)),
        ("features", f"{c.features} ({int(scaler.keep.sum())} kept columns)"),
        ("SSE", f"{km.sse:.4g}"),
        ("cluster size min / median / max", f"{counts.min()} / {int(np.median(counts))} / {counts.max()}"),
    ]
    note = _elbow_note(ctx, k)
    if note:
        summary.append(note)
    return StageOutput(datasets=datasets, attrs=attrs, seed=c.seed, summary=summary)


def _elbow_note(ctx: Context, k: int) -> tuple[str, str] | None:
    """A summary row saying that an explicit K ignores the elbow stage (when it ran): a
    peek, not an input, so that a new sweep does not remake clusters made with K given."""
    if ctx.cfg.cluster.k == "elbow":
        return None
    attrs = ctx.peek("elbow")
    try:
        chosen, cert = int(attrs["chosen_k"]), int(attrs.get("certifiable_k", -1))
    except (TypeError, KeyError, ValueError):  # not made yet (None), or not an elbow.h5 we know
        return None
    cert_text = f", certifiable K {cert}" if cert > 0 else ", no certifiable K in the sweep"
    below = " (below the certifiable K)" if 0 < k < cert else ""
    return ("elbow stage (ignored: cluster.k is explicit)", f"elbow K {chosen}{cert_text}; using K = {k}{below}")


SPEC = register(
    StageSpec(
        name="cluster",
        filename="clusters.h5",
        sections=("cluster", "bound.bias"),
        inputs=("sample", "elbow"),
        # the elbow's choice of K is read only when the config asks for it
        choose_inputs=lambda cfg: ("sample", "elbow") if cfg.cluster.k == "elbow" else ("sample",),
        peeks=("elbow",),  # the summary compares an explicit K with the elbow's
        build=build,
        required_datasets=("labels", "centroids", "feature_mean", "feature_scale", "M_hat", "N_hat", "N_hat_velocity",
                           "schedule_centroids", "counts"),
        required_attrs=("k", "sse", "features"),
        description="K-Means partition, nominal models, schedule centroids",
    )
)
