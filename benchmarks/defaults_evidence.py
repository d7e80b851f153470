"""Which scheduler lookup, schedule weights and bias model track best on the paper scenario?

Issue: the config defaults must be the ones that track better, by evidence.  This runs
the paper scenario with the scheduled controller for each variant and writes
``benchmarks/results/defaults_evidence.{json,md}``.

Variants share the paper artifacts (``artifacts/paper``, made by ``aerogs run`` if
missing) except ``bound.bias = "constant"``, which changes the clusters' features,
bounds and gains and so runs cluster, bound and tune again into
``artifacts/evidence-constant``.

Usage: ``python benchmarks/defaults_evidence.py``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import aerogs_cli.stages  # noqa: E402,F401
from aerogs_cli.artifacts import read_artifact  # noqa: E402
from aerogs_cli.core.config import Config, load_config  # noqa: E402
from aerogs_cli.laws.factory import build_controller  # noqa: E402
from aerogs_cli.core.errors import DivergenceError  # noqa: E402
from aerogs_cli.pipeline import run_stage, status  # noqa: E402
from aerogs_cli.simulation import run_metrics, simulate  # noqa: E402

OUT = ROOT / "benchmarks" / "results"


def ensure(cfg: Config, folder: Path, until: str) -> None:
    order = ["sample", "elbow", "cluster", "bound", "tune"]
    for stage in order[: order.index(until) + 1]:
        st = {r.stage: r for r in status(cfg, folder)}[stage]
        if st.state != "fresh":
            run_stage(stage, cfg, folder)


def variant(cfg: Config, folder: Path) -> dict:
    arts = {k: read_artifact(folder / f, s) for k, f, s in (
        ("samples", "samples.h5", "sample"), ("clusters", "clusters.h5", "cluster"),
        ("bounds", "bounds.h5", "bound"), ("gains", "gains.h5", "tune"))}  # fmt: skip
    bc = build_controller("scheduled", cfg, **arts)
    try:
        r = simulate(cfg.model, bc.controller, cfg.scenario, cfg.simulate, k=bc.k, T=cfg.tune.T)
    except DivergenceError as exc:
        return {"status": f"diverged at {exc.time:.2f} s"}
    m = run_metrics(r)
    return {
        "status": "ok",
        "rmse": m.rmse.tolist(),
        "max_error": m.max_error.tolist(),
        "switches": m.switches,
        "unique_clusters": m.unique_clusters,
        "total_variation": m.total_variation,
        "n_certified": int(arts["gains"].attrs["n_certified"]),
    }


def main() -> None:
    base = load_config(ROOT / "configs" / "paper.toml")
    paper_dir = ROOT / "artifacts" / "paper"
    ensure(base, paper_dir, "tune")
    ones = (1.0,) * 12
    slow_vel = tuple(0.3 if 2 <= i < 8 else 1.0 for i in range(12))
    no_vel = tuple(0.0 if 2 <= i < 8 else 1.0 for i in range(12))
    runs = {}
    for lookup in ("samples", "centroids"):
        for wname, w in (("all 1", ones), ("velocity 0.3", slow_vel), ("velocity 0", no_vel)):
            cfg = base.model_copy(update={"scheduler": base.scheduler.model_copy(update={"lookup": lookup, "weights": w})})
            key = f"bias gravity; lookup {lookup}; weights {wname}"
            runs[key] = variant(cfg, paper_dir)
            print(key, runs[key].get("rmse", runs[key]["status"]), flush=True)
    const = base.model_copy(update={"bound": base.bound.model_copy(update={"bias": "constant"})})
    const_dir = ROOT / "artifacts" / "evidence-constant"
    ensure(const, const_dir, "tune")
    for lookup in ("samples", "centroids"):
        cfg = const.model_copy(update={"scheduler": base.scheduler.model_copy(update={"lookup": lookup})})
        key = f"bias constant; lookup {lookup}; weights all 1"
        runs[key] = variant(cfg, const_dir)
        print(key, runs[key].get("rmse", runs[key]["status"]), flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "defaults_evidence.json").write_text(json.dumps(runs, indent=2))
    lines = ["| variant | eps1 RMSE [rad] | eps2 RMSE [rad] | max joint err [rad] | max attitude err [rad] | switches | unique | certified |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for k, v in runs.items():
        if v["status"] != "ok":
            lines.append(f"| {k} | {v['status']} | | | | | | |")
            continue
        r, mx = np.asarray(v["rmse"]), np.asarray(v["max_error"])
        lines.append(f"| {k} | {r[4]:.4f} | {r[5]:.4f} | {mx[4:].max():.4f} | {mx[1:4].max():.4f} | "
                     f"{v['switches']} | {v['unique_clusters']} | {v['n_certified']} |")  # fmt: skip
    (OUT / "defaults_evidence.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
