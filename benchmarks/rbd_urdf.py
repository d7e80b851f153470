"""A URDF airframe's design in the compiled engine, next to the paper design, in one run.

On a finished URDF design (``--urdf-design``, made by ``aerogs run -c configs/borinot.toml``)
and the paper design (``--paper-design``):

1. the C law (double; gravity online over the airframe's model tables) against the Python
   law on states near the URDF design's scenario (Q relative to the largest |Q|, clusters);
2. the compiled closed loop against the Python loop (Pinocchio plant) on its scenario;
3. Monte Carlo 100 x 30 s with the compiled engine (``validation.monte_carlo``, each
   design's own envelope and noise), the URDF design against the paper design.

Writes ``benchmarks/results/rbd_urdf.{json,md}``; records the load average before and after.
Usage: ``python benchmarks/rbd_urdf.py --urdf-config configs/borinot.toml --urdf-design DIR
--paper-design artifacts/paper [--mc 100]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aerogs_cli.airframe import airframe  # noqa: E402
from aerogs_cli.core.config import load_config  # noqa: E402
from aerogs_cli.design.folder import design_of  # noqa: E402
from aerogs_cli.flight import CompiledLaw, read_design_artifacts  # noqa: E402
from aerogs_cli.flight.closed_loop import c_design_for  # noqa: E402
from aerogs_cli.simulation import reference, simulate  # noqa: E402
from aerogs_cli.simulation.scenario import payload_at  # noqa: E402
from aerogs_cli.validation.checks import mc_scenarios, monte_carlo  # noqa: E402

OUT = ROOT / "benchmarks" / "results"


def law_equality(cfg, bc, n=2000, seed=0) -> dict:
    af = airframe(cfg)
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, cfg.scenario.duration, n))
    q_des, qd_des, qdd_des = reference(cfg.scenario, t)
    x = (q_des + rng.normal(size=q_des.shape) * 0.02, qd_des + rng.normal(size=q_des.shape) * 0.2, q_des, qd_des,
         qdd_des, payload_at(cfg.scenario, t))  # fmt: skip
    d = c_design_for(bc.controller, af, saturation=cfg.simulate.saturation, T=bc.T, dt=1.0 / cfg.simulate.control_rate)
    got, ref = CompiledLaw(d).batch(*x), bc.controller.batch(*x)
    same = (np.sort(got.clusters, axis=1) == np.sort(ref.clusters, axis=1)).all(axis=1)
    rel = float(np.max(np.abs(got.Q[same] - ref.Q[same])) / np.max(np.abs(ref.Q[same])))
    return {"states": n, "same_clusters": int(same.sum()), "Q_rel": rel, "gravity_online": bool(d.tables.gravity_online),
            "model_tables": d.tables.model is not None, "rotors": d.tables.n_rotors}  # fmt: skip


def loop_equality(cfg, bc) -> dict:
    af = airframe(cfg)
    runs = {}
    for engine in ("python", "compiled"):
        sim = cfg.simulate.model_copy(update={"engine": engine})
        t0 = time.perf_counter()
        runs[engine] = simulate(af, bc.controller, cfg.scenario, sim, k=max(bc.k, 1), T=bc.T)
        runs[engine + "_s"] = time.perf_counter() - t0
    a, b = runs["compiled"], runs["python"]
    return {"duration_s": cfg.scenario.duration, "max_dq": float(np.max(np.abs(a.q - b.q))),
            "max_du_rel": float(np.max(np.abs(a.u - b.u)) / np.max(np.abs(b.u))),
            "same_clusters": bool(np.array_equal(np.sort(a.neighbors, axis=1), np.sort(b.neighbors, axis=1))),
            "python_s": runs["python_s"], "compiled_s": runs["compiled_s"]}  # fmt: skip


def mc_time(cfg, bc, n_mc: int) -> dict:
    c = cfg.model_copy(update={"simulate": cfg.simulate.model_copy(update={"engine": "compiled"})})
    scen = mc_scenarios(c, n_mc, 30.0, c.validation.mc_seed)
    t0 = time.perf_counter()
    mc = monte_carlo(c, bc, scen, n_jobs=1)
    wall = time.perf_counter() - t0
    rm = np.nanmedian(mc.rmse[:, 4:], axis=0)
    return {"n": n_mc, "duration_s": 30.0, "wall_s": wall, "diverged": int(np.sum(mc.diverged)),
            "joint_rmse_median": [float(v) for v in rm]}  # fmt: skip


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--urdf-config", default=str(ROOT / "configs" / "borinot.toml"))
    ap.add_argument("--urdf-design", required=True)
    ap.add_argument("--paper-config", default=str(ROOT / "configs" / "paper.toml"))
    ap.add_argument("--paper-design", default=str(ROOT / "artifacts" / "paper"))
    ap.add_argument("--mc", type=int, default=100)
    args = ap.parse_args()
    res = {"command": "python benchmarks/rbd_urdf.py " + " ".join(sys.argv[1:]), "load_before": os.getloadavg()[0]}
    designs = {}
    for label, cpath, dpath in (("urdf", args.urdf_config, args.urdf_design), ("paper", args.paper_config, args.paper_design)):
        cfg = load_config(cpath)
        designs[label] = (cfg, design_of(**read_design_artifacts(Path(dpath))).controller("scheduled", cfg))
    cfg, bc = designs["urdf"]
    res["law"] = law_equality(cfg, bc)
    res["loop"] = loop_equality(cfg, bc)
    res["mc"] = {label: mc_time(c, b, args.mc) for label, (c, b) in designs.items()}
    res["load_after"] = os.getloadavg()[0]
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "rbd_urdf.json").write_text(json.dumps(res, indent=2))
    law, loop, mc = res["law"], res["loop"], res["mc"]
    md = [
        "# A URDF design in the compiled engine, next to the paper design", "",
        f"Command: `{res['command']}`; load average (1 min) {res['load_before']:.2f} before, "
        f"{res['load_after']:.2f} after (2 cores shared with other jobs; the ratio is from this one run).", "",
        f"- C law vs Python law (double, scheduled, gravity online over the model tables: {law['model_tables']}, "
        f"{law['rotors']} rotors), {law['states']} states near the URDF design's scenario: same clusters on "
        f"{law['same_clusters']}, max |dQ| / max |Q| {law['Q_rel']:.1e} on those.",
        f"- Compiled loop vs Python loop ({loop['duration_s']:g} s scenario): max |dq| {loop['max_dq']:.1e}, "
        f"max |du| / max |u| {loop['max_du_rel']:.1e}, same clusters: {loop['same_clusters']} "
        f"({loop['compiled_s']:.2f} s compiled, {loop['python_s']:.2f} s Python, wall).", "",
        "| Monte Carlo, compiled engine | runs x s | wall (s) | ratio | diverged | joint RMSE median (rad) |",
        "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for label, m in mc.items():
        md.append(f"| {label} design | {m['n']} x {m['duration_s']:g} | {m['wall_s']:.1f} | "
                  f"{m['wall_s'] / mc['paper']['wall_s']:.2f} | {m['diverged']} | "
                  + ", ".join(f"{v:.2e}" for v in m["joint_rmse_median"]) + " |")  # fmt: skip
    (OUT / "rbd_urdf.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
