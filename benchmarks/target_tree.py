"""The k-d tree lookup on the flight computer's instruction set (Cortex-M7): a design whose
joints are a space-filling design (``configs/borinot-arm5.toml``: 5 joints, 1,024 joint
points x 8 payloads).

The scheduled law as ``aerogs export`` writes it (the tree lookup,
``aerogs_cli/flight/c/lookup_tree.inc``), in float and double: cross-compiled with
``arm-none-eabi-gcc`` (:mod:`aerogs_cli.flight.target`), stepped in the unicorn emulator
on every ``--every``-th state of the design's run (one vehicle state carried through, in
order) and on ``--random`` envelope states (each from a reset state), against the x86
build of the same export; instructions per step and in the lookup, samples whose distance
was formed, stack (static worst case and measured), flash, RAM.

**The worst case, forced**: the same export with every sample relabelled to one cluster
(the k = 2 list then never fills, so nothing is ever pruned): every node's bound, every
joint point and every sample's distance and vote, on ``--worst`` states.  The real law
differs on that path only by the full list's test per node and per sample (a compare and
a branch) and a second list entry to scan per vote; :func:`worst_bound` adds them.

Writes ``benchmarks/results/target-tree-NAME.{json,md}``.
Usage: ``python benchmarks/target_tree.py --artifacts DESIGN --config configs/borinot-arm5.toml [--every 1]
[--random 2000] [--worst 20] [--name arm5]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aerogs_cli.airframe import airframe  # noqa: E402
from aerogs_cli.artifacts import read_artifact  # noqa: E402
from aerogs_cli.core.config import load_config  # noqa: E402
from aerogs_cli.design.folder import load_design  # noqa: E402
from aerogs_cli.design.schedule import bind_envelope  # noqa: E402
from aerogs_cli.flight.export import export_design, export_tables, search_tables  # noqa: E402
from aerogs_cli.flight.tables import law_tables  # noqa: E402
from aerogs_cli.flight.target import TARGET_FLAGS, build_target  # noqa: E402
from aerogs_cli.flight.target_check import check_target, flight_states, random_states, run_states  # noqa: E402
from aerogs_cli.flight.tree import visit_bound  # noqa: E402
from target_report import machine, summary, triple, write_results  # noqa: E402

#: Allowances for what the real law's path may add per node and per sample over the forced
#: one (read from the float disassembly of ``ag_lookup_tree``): per node the full list's
#: test (the smallest slice term added to the bound, loads, a compare, the flags move, a
#: branch: <= 10); per sample the full list's test (<= 6), a second list entry to scan (6)
#: and an insertion into the full list instead of an update (<= 18).
EXTRA_PER_NODE = 10
EXTRA_PER_SAMPLE = 6 + 6 + 18



def worst_bound(forced_lookup_max: int, nodes: int, samples: int) -> int:
    """The lookup's worst case: the forced path plus what the real path adds (see the module)."""
    return int(forced_lookup_max + EXTRA_PER_NODE * nodes + EXTRA_PER_SAMPLE * samples)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--artifacts", type=Path, required=True)
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "borinot-arm5.toml")
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--random", type=int, default=2000)
    ap.add_argument("--worst", type=int, default=20)
    ap.add_argument("--work", type=Path, default=Path("/tmp/aerogs-target-tree-bench"))
    ap.add_argument("--name", default="arm5")
    args = ap.parse_args()
    cfg = load_config(args.config)
    design = load_design(args.artifacts)
    af = airframe(cfg)
    sim = read_artifact(args.artifacts / "simulation.h5", "simulate")
    flight = flight_states(cfg, sim, args.every)
    rnd = random_states(bind_envelope(cfg.envelope, af), args.random, 0)
    shown = args.config.resolve().relative_to(ROOT) if args.config.resolve().is_relative_to(ROOT) else args.config
    res: dict = {"command": f"python benchmarks/target_tree.py --artifacts {args.artifacts} --config {shown} "
                            f"--every {args.every} --random {args.random} --worst {args.worst} --name {args.name}",
                 "flags": " ".join(TARGET_FLAGS), "date": time.strftime("%Y-%m-%d", time.gmtime()),
                 "machine": machine(), "run": {}, "random": {}, "forced": {}}  # fmt: skip
    t_start = time.perf_counter()
    out = args.work / "scheduled"
    exp = export_design(design, out)
    res["export_tables"] = {"float": exp.total_float, "double": exp.total_double}
    # the tables as the export made them, and the forced worst case: one cluster everywhere
    bc = design.controller("scheduled")
    t = law_tables(bc.controller, af, saturation=cfg.simulate.saturation, T=bc.T, dt=1.0 / cfg.simulate.control_rate,
                   samples_schedule=np.asarray(design.artifacts["sample"]["schedule"], float),
                   labels=np.asarray(design.artifacts["cluster"]["labels"]))  # fmt: skip
    tt = search_tables(t.lookup)
    vb = visit_bound(tt)
    res["tree"] = {"nodes": tt.n_nodes, "depth": tt.depth, "leaf_points_max": int(tt.node[:, 1].max()),
                   "points": vb.points, "slices": tt.n_slices, "samples": vb.samples, "k": t.k}  # fmt: skip
    lk = t.lookup
    forced_t = dataclasses.replace(t, lookup=dataclasses.replace(lk, labels=np.where(lk.labels >= 0, 0, -1).astype(np.int16)))
    forced = args.work / "forced"
    export_tables(forced_t, forced, meta={"note": "forced worst case: one cluster everywhere"})
    for precision in ("float", "double"):
        build = build_target(out, out / "cortex-m7", precision)
        t0 = time.perf_counter()
        res["run"][precision] = summary(check_target(build, out, flight, mode="sequence")) | {"wall_s": time.perf_counter() - t0}
        print("run", precision, res["run"][precision]["instructions"], res["run"][precision]["lookup"], flush=True)
        n = len(rnd) if precision == "float" else max(1, len(rnd) // 10)
        t0 = time.perf_counter()
        res["random"][precision] = summary(check_target(build, out, rnd[:n], mode="reset")) | {"wall_s": time.perf_counter() - t0}
        print("random", precision, res["random"][precision]["instructions"], res["random"][precision]["lookup"], flush=True)
        fb = build_target(forced, forced / "cortex-m7", precision)
        states = np.concatenate([flight[:: max(1, len(flight) // args.worst)][: args.worst // 2], rnd[: args.worst // 2]])
        fr = run_states(fb, states, mode="reset")
        if not np.all(fr.visited == vb.samples):
            raise SystemExit(f"the forced run formed {sorted(set(fr.visited.tolist()))} distances, not {vb.samples}")
        res["forced"][precision] = summary(fr) | {"bound": worst_bound(int(fr.lookup.max()), vb.nodes, vb.samples)}
        print("forced", precision, res["forced"][precision]["lookup"], res["forced"][precision]["bound"], flush=True)
    stem = f"target-tree-{args.name}"
    write_results(res, stem, markdown, t_start)



def markdown(r: dict) -> str:
    tr = r["tree"]
    lines = ["# The k-d tree lookup on a Cortex-M7 (emulated instruction counts)", "",
             f"Command: `{r['command']}` ({r['date']}; 2-core AMD EPYC, load average "
             f"{r['machine']['load_average_at_start'][0]:.1f} at start: instruction counts do not depend on the load); "
             f"compiler flags `arm-none-eabi-gcc {r['flags']}`; unicorn 2.1.4 (Cortex-M7 model, Thumb). Instructions: "
             "architecturally executed, inside `aerogs_step`; lookup: inside `aerogs_lookup`; samples: distances "
             "formed by the lookup.", "",
             f"Tree: {tr['points']:,} joint points x {tr['slices']} slices = {tr['samples']:,} samples, {tr['nodes']} "
             f"nodes (depth {tr['depth']}, leaves of <= {tr['leaf_points_max']} points), k = {tr['k']}.", "",
             "| states | precision | instructions per step, median / p99 / max | of which lookup | samples formed | "
             "stack measured / static (B) | flash / RAM (KB) | tables (KB) | vs x86 |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for what, label in (("run", "the design's run, in order"), ("random", "random envelope states, from reset"),
                        ("forced", "forced worst case (nothing pruned)")):  # fmt: skip
        for p in ("float", "double"):
            s = r[what][p]
            lines.append(f"| {label} ({s['steps']:,}) | {p} | {triple(s['instructions'])} | {triple(s['lookup'])} | "
                         f"{triple(s['visited'])} | {s['stack_measured_max']} / {s['stack_static']} | "
                         f"{s['flash'] / 1024:.1f} / {s['ram'] / 1024:.1f} | {s['tables'] / 1024:.1f} | "
                         + (f"{s['max_rel_error_vs_x86']:.2g} (tol. {s['tolerance']:g}) |" if what != "forced" else "- |"))  # fmt: skip
    lines += ["", "Worst case of the lookup, any key: every node once and every sample once "
              f"({tr['nodes']} box bounds, {tr['points']:,} joint parts, {tr['samples']:,} sample distances and votes). "
              "In instructions: the forced run's largest lookup plus allowances of "
              f"{EXTRA_PER_NODE} per node and {EXTRA_PER_SAMPLE} per sample for the branches the real path may take "
              "instead (the full list's tests, its second entry, insertions): "
              f"{r['forced']['float']['bound']:,} (float), {r['forced']['double']['bound']:,} (double).", "",
              f"Wall time of the benchmark: {r['wall_s']:.0f} s.", ""]  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    main()
