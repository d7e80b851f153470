"""The exported law on the flight computer's instruction set (Cortex-M7), per law.

For each exported law of a finished design (scheduled with the bounded lookup, what
``aerogs export`` writes; scheduled with the best-first lookup, for comparison; hard
switching; the global model), in float and double: cross-compile with
``arm-none-eabi-gcc`` (:mod:`aerogs_cli.flight.target`), step every ``--every``-th
state of the design's paper run in the unicorn emulator (one vehicle state carried
through, in order) against the x86 build of the same export, and count the
instructions per step and in the lookup; stack (static worst case over the call graph,
measured by painting), flash and RAM.  Then ``--random`` states over the envelope with
off-grid payloads, each from a reset state (float; double on a tenth of them), for the
scheduled law with either lookup.  Computed torque is not exported (no table: its
model runs in the compiled closed loop only).

Writes ``benchmarks/results/target.{json,md}`` (``--name borinot``: ``target-borinot.*``).
Usage: ``python benchmarks/target.py [--artifacts artifacts/paper] [--config configs/paper.toml] [--every 10]
[--random 20000] [--name NAME]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aerogs_cli.artifacts import read_artifact  # noqa: E402
from aerogs_cli.core.config import load_config  # noqa: E402
from aerogs_cli.design.folder import load_design  # noqa: E402
from aerogs_cli.flight.export import export_design  # noqa: E402
from aerogs_cli.flight.target import TARGET_FLAGS, build_target  # noqa: E402
from aerogs_cli.flight.target_check import check_target, flight_states, random_states  # noqa: E402
from target_report import machine, summary, triple, write_results  # noqa: E402

LAWS = (("scheduled", "scheduled", "bounded"), ("scheduled (best-first lookup)", "scheduled", "best-first"),
        ("hard switch", "hard-switch", "bounded"), ("global", "global", "bounded"))  # fmt: skip



def fit(run) -> dict:
    """instructions of the lookup ~ a + b * samples visited (least squares)."""
    x, y = run.visited.astype(float), run.lookup.astype(float)
    A = np.column_stack([np.ones_like(x), x])
    (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    r2 = 1 - ((y - A @ [a, b]) ** 2).sum() / max(1e-300, ((y - y.mean()) ** 2).sum())
    return {"base": float(a), "per_visit": float(b), "r2": float(r2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--artifacts", type=Path, default=ROOT / "artifacts" / "paper")
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "paper.toml")
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--random", type=int, default=20000)
    ap.add_argument("--work", type=Path, default=Path("/tmp/aerogs-target-bench"))
    ap.add_argument("--name", default="", help="results file suffix (target-NAME.md); default: target.md")
    args = ap.parse_args()
    cfg = load_config(args.config)
    design = load_design(args.artifacts)
    sim = read_artifact(args.artifacts / "simulation.h5", "simulate")
    flight = flight_states(cfg, sim, args.every)
    rnd = random_states(cfg.envelope, args.random, 0)
    res: dict = {"command": f"python benchmarks/target.py --artifacts {args.artifacts} --config {args.config} "
                            f"--every {args.every} --random {args.random}" + (f" --name {args.name}" if args.name else ""),
                 "flags": " ".join(TARGET_FLAGS), "machine": machine(), "laws": {}, "random": {}}  # fmt: skip
    t_start = time.perf_counter()
    for label, controller, lookup in LAWS:
        out = args.work / f"{controller}-{lookup}"
        exp = export_design(design, out, controller=controller, lookup=lookup)
        res["laws"][label] = {"export_tables_float": exp.total_float, "export_tables_double": exp.total_double}
        for precision in ("float", "double"):
            build = build_target(out, out / "cortex-m7", precision)
            t0 = time.perf_counter()
            run = check_target(build, out, flight, mode="sequence")
            res["laws"][label][precision] = summary(run) | {"wall_s": time.perf_counter() - t0}
            print(label, precision, res["laws"][label][precision]["instructions"], flush=True)
            if controller == "scheduled":
                n = len(rnd) if precision == "float" else max(1, len(rnd) // 10)
                t0 = time.perf_counter()
                rr = check_target(build, out, rnd[:n], mode="reset")
                res["random"].setdefault(label, {})[precision] = summary(rr) | {"fit": fit(rr),
                                                                                "wall_s": time.perf_counter() - t0}
                print(label, precision, "random", res["random"][label][precision]["instructions"], flush=True)
    from aerogs_cli.flight import read_design_artifacts
    from aerogs_cli.flight.bounded import bounded_tables, payload_visit_bound, visit_bound
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.flight.tables import law_tables

    arts = read_design_artifacts(args.artifacts)
    bc = design_of(**arts).controller("scheduled", cfg)
    schedule, labels = np.asarray(arts["samples"]["schedule"], float), np.asarray(arts["clusters"]["labels"])
    t = law_tables(bc.controller, cfg.model, saturation=True, T=bc.T, dt=1 / cfg.simulate.control_rate,
                   samples_schedule=schedule, labels=labels)  # fmt: skip
    bt = bounded_tables(t.lookup)
    t0 = time.perf_counter()
    pb, pseen = payload_visit_bound(t.lookup, bt, evaluations=400_000)
    res["visit_bound"] = visit_bound(t.lookup, bt).__dict__ | {"samples_payload_box": pb, "samples_payload_box_attained": pseen,
                                                               "payload_bound_s": time.perf_counter() - t0}  # fmt: skip
    stem = f"target-{args.name}" if args.name else "target"
    write_results(res, stem, markdown, t_start)



def markdown(r: dict) -> str:
    lines = ["# The exported law on a Cortex-M7 (emulated instruction counts)", "",
             f"Command: `{r['command']}`; compiler flags `arm-none-eabi-gcc {r['flags']}`; unicorn 2.1.4 "
             f"(Cortex-M7 model, Thumb); load average {r['machine']['load_average_at_start'][0]:.1f} at start "
             f"(instruction counts do not depend on the load). Instructions: architecturally executed (IT-block "
             f"instructions whose condition fails included), inside `aerogs_step`; lookup: inside `aerogs_lookup`.",
             "", "## Paper run (every state stepped in order)", "",
             "| law | precision | instructions per step, median / p99 / max | of which lookup | stack measured / "
             "static worst case (B) | flash / RAM (KB) | tables (KB) | vs x86 (max rel. command diff.) |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for label, d in r["laws"].items():
        for p in ("float", "double"):
            s = d[p]
            lines.append(f"| {label} | {p} | {triple(s['instructions'])} | {triple(s['lookup'])} | {s['stack_measured_max']} / "
                         f"{s['stack_static']} | {s['flash'] / 1024:.1f} / {s['ram'] / 1024:.1f} | {s['tables'] / 1024:.1f} | "
                         f"{s['max_rel_error_vs_x86']:.2g} (tol. {s['tolerance']:g}) |")  # fmt: skip
    steps = next(iter(r["laws"].values()))["float"]["steps"]
    lines += ["", f"{steps} states of the paper run.", "", "## Random envelope states, each from a reset state", "",
              "| law | precision | states | instructions per step, median / p99 / max | of which lookup | samples "
              "visited (max) | lookup ~ a + b x visited |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for label, d in r["random"].items():
        for p, s in d.items():
            f = s["fit"]
            lines.append(f"| {label} | {p} | {s['steps']:,} | {triple(s['instructions'])} | {triple(s['lookup'])} | "
                         f"{s['visited_max']} | {f['base']:,.0f} + {f['per_visit']:.0f} x (r^2 {f['r2']:.2f}) |")  # fmt: skip
    vb = r.get("visit_bound")
    if vb:
        lines += ["", "## Bounded lookup: counts bounded by construction (`aerogs_cli.flight.bounded.visit_bound`)", "",
                  "| joint key | slices scanned | samples visited | failed pruning tests | payload terms on a change |",
                  "|---|---|---|---|---|",
                  f"| inside the box | <= {vb['slices']} | <= {vb['samples']:,} | <= {vb['tests']:,} | <= {vb['values']} |",
                  f"| inside the box, payload key inside the training payloads' box (branch and bound) | - | "
                  f"<= {vb['samples_payload_box']:,} (the same sum at one key reaches {vb['samples_payload_box_attained']:,}) | "
                  f"<= {vb['tests']:,} | <= {vb['values']} |",
                  f"| outside by less than the margin | <= {vb['slices']} | <= {vb['samples_margin']:,} | "
                  f"<= {vb['tests_margin']:,} | <= {vb['values']} |",
                  f"| beyond the margin | <= {vb['slices']} | <= {vb['samples_beyond']:,} (every sample) | - | "
                  f"<= {vb['values_beyond']} |", "",
                  f"Every row but the second: any payload; largest slice radius {vb['radius']:.3f}; {vb['n_slices']} slice groups of "
                  f"{vb['n_joint']} joint points. Most visited in the runs above: "
                  f"{r['laws']['scheduled']['float']['visited_max']} (paper run, float), "
                  f"{r['random']['scheduled']['float']['visited_max']} (random states, float)."]  # fmt: skip
    lines += ["", f"Wall time of the benchmark: {r['wall_s']:.0f} s.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
