"""Mini-batch vs full K-Means for the elbow sweep, at paper scale.

The ``elbow`` stage sweeps K with mini-batch K-Means (``configs/paper.toml``: K = 10..500
step 10, 28,880 samples).  This benchmark runs, on the same standardised features
(:func:`aerogs_cli.design.clustering.sample_features`) and the same K values and seed:

* the configured mini-batch sweep (``fit_kmeans(method="minibatch")`` with the config's
  ``batch_size`` and ``n_init``, as the stage does);
* a plain full K-Means sweep (``sklearn.cluster.KMeans``, ``n_init=1``);

and reports the elbow that the configured rule (``elbow.rule``; the raw max-chord rule too) picks on each SSE
curve, their relative difference (the requirement: within 10 %), the largest relative
difference between the two SSE curves, and the wall times.  Both sweeps run one K after
the other in this process with ``--threads`` BLAS/OpenMP threads (default 1: what each of
the stage's ``n_jobs = 2`` workers gets on a 2-core machine; small K-Means fits with more
threads than free cores lose most of their time spin-waiting).
Optionally (``--stage``) it also times :func:`aerogs_cli.design.ksweep.elbow_sweep` exactly as
the stage runs it (with the gamma_m bounds and the configured ``n_jobs``).

If ``samples.h5`` is missing from the artifacts folder, the ``sample`` stage is run first.

Usage::

    python benchmarks/elbow_compare.py [--config configs/paper.toml] [--artifacts artifacts/paper] [--stage]

Writes ``benchmarks/results/elbow_compare.json`` and ``benchmarks/results/elbow_compare.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import sklearn
from sklearn.cluster import KMeans
from threadpoolctl import threadpool_limits

import aerogs_cli.stages  # noqa: F401  (registers the stages)
from aerogs_cli.artifacts import read_artifact
from aerogs_cli.design.clustering import ELBOW_RULES, fit_kmeans, group_mean, max_chord_elbow, sample_features
from aerogs_cli.core.config import load_config
from aerogs_cli.design.ksweep import elbow_sweep
from aerogs_cli.pipeline import default_artifacts_dir, run_stage

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results"


def _log(msg: str) -> None:
    print(msg, flush=True)


def _sse(X: np.ndarray, labels: np.ndarray, k: int) -> float:
    """Within-cluster sum of squares about the member means (as ``fit_kmeans`` does)."""
    c = group_mean(X, labels, k)
    return float(((X - c[labels]) ** 2).sum())


def minibatch_sweep(X, ks, e, seed=None):
    seed = e.seed if seed is None else seed
    sse, times = [], []
    for k in ks:
        t0 = time.perf_counter()
        r = fit_kmeans(X, k, seed=seed, n_init=e.n_init, method="minibatch", batch_size=e.batch_size)
        times.append(time.perf_counter() - t0)
        sse.append(r.sse)
        _log(f"  minibatch K={k:4d}  SSE={r.sse:12.2f}  {times[-1]:6.2f} s")
    return np.asarray(sse), np.asarray(times)


def full_sweep(X, ks, seed):
    sse, inertia, n_iter, times = [], [], [], []
    for k in ks:
        t0 = time.perf_counter()
        km = KMeans(n_clusters=k, n_init=1, random_state=seed).fit(X)
        times.append(time.perf_counter() - t0)
        labels = km.labels_.astype(np.int64)
        if np.bincount(labels, minlength=k).min() == 0:
            raise RuntimeError(f"full K-Means left an empty cluster at K = {k}")
        sse.append(_sse(X, labels, k))
        inertia.append(float(km.inertia_))
        n_iter.append(int(km.n_iter_))
        _log(f"  full      K={k:4d}  SSE={sse[-1]:12.2f}  iters={km.n_iter_:3d}  {times[-1]:6.2f} s")
    return np.asarray(sse), np.asarray(inertia), np.asarray(n_iter), np.asarray(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper.toml"))
    ap.add_argument("--artifacts", default=None, help="artifacts folder [default: artifacts/<config stem>]")
    ap.add_argument("--stage", action="store_true", help="also time elbow_sweep as the stage runs it")
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--threads", type=int, default=1, help="BLAS/OpenMP threads of the two sweeps (0: unlimited)")
    ap.add_argument(
        "--extra-seeds", default="", help="comma-separated further seeds: both sweeps again, for the elbow's seed spread"
    )
    args = ap.parse_args(argv)

    cfg = load_config(args.config)
    rule = ELBOW_RULES[cfg.elbow.rule]  # the configured rule decides; the raw rule is reported too
    folder = Path(args.artifacts) if args.artifacts else ROOT / default_artifacts_dir(args.config)
    samples_path = folder / "samples.h5"
    if not samples_path.exists():
        _log(f"{samples_path} missing: running the sample stage")
        run_stage("sample", cfg, folder)
    s = read_artifact(samples_path, "sample")
    c, e = cfg.cluster, cfg.elbow
    X, scaler = sample_features(s["M"], s["N"], s["G"], kind=c.features, w_n=c.w_n, bias=cfg.bound.bias)
    ks = np.asarray(e.k_values, dtype=np.int64)
    _log(f"{len(X)} samples, {X.shape[1]} features ({c.features}), K = {ks[0]}..{ks[-1]} ({len(ks)} values)")

    limit = threadpool_limits(args.threads) if args.threads > 0 else threadpool_limits(None)
    with limit:
        _log("mini-batch sweep (configured)")
        t0 = time.perf_counter()
        sse_mb, t_mb = minibatch_sweep(X, ks, e)
        wall_mb = time.perf_counter() - t0

        _log("full K-Means sweep")
        t0 = time.perf_counter()
        sse_full, inertia_full, iters_full, t_full = full_sweep(X, ks, e.seed)
        wall_full = time.perf_counter() - t0

        extra = []
        for seed in [int(v) for v in args.extra_seeds.split(",") if v.strip()]:
            _log(f"seed {seed}: mini-batch and full sweeps")
            mb_s, _ = minibatch_sweep(X, ks, e, seed=seed)
            fu_s = full_sweep(X, ks, seed)[0]
            extra.append({
                "seed": seed,
                "minibatch_elbow_k": rule(ks, mb_s),
                "full_elbow_k": rule(ks, fu_s),
                "minibatch_elbow_k_raw": max_chord_elbow(ks, mb_s),
                "full_elbow_k_raw": max_chord_elbow(ks, fu_s),
                "sse_max_rel_diff": float((np.abs(mb_s - fu_s) / fu_s).max()),
                "minibatch_sse": mb_s.tolist(),
                "full_sse": fu_s.tolist(),
            })  # fmt: skip
            _log(f"  elbow: mini-batch {extra[-1]['minibatch_elbow_k']}, full {extra[-1]['full_elbow_k']}")

    k_mb = rule(ks, sse_mb)
    k_full = rule(ks, sse_full)
    rel_k = abs(k_mb - k_full) / k_full
    rel_sse = np.abs(sse_mb - sse_full) / sse_full
    i_max = int(np.argmax(rel_sse))

    stage = None
    if args.stage:
        _log(f"elbow_sweep as the stage runs it (n_jobs = {e.n_jobs}, with gamma_m)")
        b = cfg.bound
        t0 = time.perf_counter()
        r = elbow_sweep(
            X, s["M"], tuple(int(k) for k in ks), seed=e.seed, method=e.method, n_init=e.n_init,
            batch_size=e.batch_size, formulation=b.formulation, percentile=b.percentile,
            nominal=b.nominal, gamma_m_target=b.gamma_m_target, rule=e.rule, n_jobs=e.n_jobs,
        )  # fmt: skip
        stage = {
            "wall_s": time.perf_counter() - t0,
            "chosen_k": int(r.chosen_k),
            "certifiable_k": int(r.certifiable_k),
            "sse_max_abs_diff_vs_serial_minibatch": float(np.abs(r.sse - sse_mb).max()),
        }
        _log(f"  {stage}")

    result = {
        "config": _rel(args.config),
        "threads": args.threads,
        "n_samples": int(len(X)),
        "n_features": int(X.shape[1]),
        "features": c.features,
        "k_values": ks.tolist(),
        "seed": e.seed,
        "rule": cfg.elbow.rule,
        "minibatch": {
            "batch_size": e.batch_size,
            "n_init": e.n_init,
            "elbow_k": int(k_mb),
            "elbow_k_raw": int(max_chord_elbow(ks, sse_mb)),
            "wall_s": wall_mb,
            "sse": sse_mb.tolist(),
            "time_s": t_mb.tolist(),
        },
        "full": {
            "n_init": 1,
            "elbow_k": int(k_full),
            "elbow_k_raw": int(max_chord_elbow(ks, sse_full)),
            "wall_s": wall_full,
            "sse": sse_full.tolist(),
            "inertia": inertia_full.tolist(),
            "n_iter": iters_full.tolist(),
            "time_s": t_full.tolist(),
        },
        "elbow_rel_diff": rel_k,
        "elbow_within_10pct": bool(rel_k <= 0.10),
        "sse_max_rel_diff": float(rel_sse.max()),
        "sse_max_rel_diff_at_k": int(ks[i_max]),
        "sse_mean_rel_diff": float(rel_sse.mean()),
        "sse_minibatch_above_full_fraction": float((sse_mb > sse_full).mean()),
        "speedup_full_over_minibatch": wall_full / wall_mb,
        "near_max_band_1pct": {"minibatch": _band(ks, sse_mb), "full": _band(ks, sse_full)},
        "extra_seeds": extra,
        "stage_elbow_sweep": stage,
        "machine": {
            "python": platform.python_version(),
            "sklearn": sklearn.__version__,
            "numpy": np.__version__,
            "cpus": os.cpu_count(),
            "load_avg_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        },
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "elbow_compare.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "elbow_compare.md").write_text(_markdown(result))
    _log((out / "elbow_compare.md").read_text())
    return 0 if result["elbow_within_10pct"] else 1


def _chord(ks, sse):
    x = (ks - ks[0]) / (ks[-1] - ks[0])
    y = (sse - sse[-1]) / (sse[0] - sse[-1])
    return (1.0 - x) - y


def _band(ks, sse, tol=0.01):
    """K values whose chord distance is within ``tol`` (relative) of the maximum."""
    d = _chord(np.asarray(ks, float), np.asarray(sse, float))
    return [int(k) for k in np.asarray(ks)[d >= (1.0 - tol) * d.max()]]


def _rel(path: str) -> str:
    p = Path(path).resolve()
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(path)


def _markdown(r: dict) -> str:
    mb, fu = r["minibatch"], r["full"]
    ks = r["k_values"]
    lines = [
        "# Elbow sweep: mini-batch vs full K-Means",
        "",
        f"{r['n_samples']:,} samples, {r['n_features']} standardised features ({r['features']}), "
        f"K = {ks[0]}..{ks[-1]} ({len(ks)} values), seed {r['seed']}, `{r['config']}`, "
        f"{r['threads'] or 'unlimited'} thread(s) per sweep.",
        "",
        f"| sweep | elbow K ({r['rule']}, configured) | elbow K (raw max-chord) | wall time (s) |",
        "| --- | ---: | ---: | ---: |",
        f"| mini-batch (batch {mb['batch_size']}, n_init {mb['n_init']}) | {mb['elbow_k']} | {mb['elbow_k_raw']} | {mb['wall_s']:.1f} |",
        f"| full K-Means (n_init 1) | {fu['elbow_k']} | {fu['elbow_k_raw']} | {fu['wall_s']:.1f} |",
        "",
        "| comparison | value |",
        "| --- | ---: |",
        f"| elbow relative difference | {100 * r['elbow_rel_diff']:.1f} % "
        f"({'within' if r['elbow_within_10pct'] else 'NOT within'} 10 %) |",
        f"| SSE curves, max relative difference | {100 * r['sse_max_rel_diff']:.2f} % (at K = {r['sse_max_rel_diff_at_k']}) |",
        f"| SSE curves, mean relative difference | {100 * r['sse_mean_rel_diff']:.2f} % |",
        f"| K values where mini-batch SSE > full SSE | {100 * r['sse_minibatch_above_full_fraction']:.0f} % |",
        f"| full / mini-batch wall time | {r['speedup_full_over_minibatch']:.1f} x |",
    ]
    band = r["near_max_band_1pct"]
    lines.append(
        f"| K within 1 % of the max chord distance | mini-batch {band['minibatch'][0]}..{band['minibatch'][-1]}, "
        f"full {band['full'][0]}..{band['full'][-1]} |"
    )
    for x in r.get("extra_seeds", []):
        lines.append(
            f"| seed {x['seed']}: elbow mini-batch / full ({r['rule']}; raw), SSE max rel. diff | "
            f"{x['minibatch_elbow_k']} / {x['full_elbow_k']}; {x['minibatch_elbow_k_raw']} / {x['full_elbow_k_raw']}, "
            f"{100 * x['sse_max_rel_diff']:.2f} % |"
        )
    st = r.get("stage_elbow_sweep")
    if st:
        lines.append(
            f"| `elbow_sweep` as the stage runs it (with gamma_m) | {st['wall_s']:.1f} s, elbow {st['chosen_k']}, "
            f"certifiable K {st['certifiable_k']} |"
        )
    lines += ["", f"Machine: {r['machine']['cpus']} CPUs, Python {r['machine']['python']}, "
              f"scikit-learn {r['machine']['sklearn']}; load average at the end {r['machine']['load_avg_at_end']}.", ""]  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
