"""Every exported law of one or more designs on the Cortex-M7 (emulated), side by side.

For each design given (a finished design folder and its config) and each law ``aerogs
export`` writes (scheduled with the bounded lookup, hard switch, global, exact computed
torque), in float and double: cross-compile (:mod:`aerogs_cli.flight.target`), step every
``--every``-th state of the design's own ``simulation.h5`` in order in the emulator
against the x86 build of the same export (:func:`~aerogs_cli.flight.target_check.check_target`),
and report instructions per step (median / p99 / max), of which in the lookup, the stack
(static worst case over the call graph and measured), flash, RAM and the tables.  The
random reset-state runs of the scheduled law's lookup are ``benchmarks/target.py``'s.

Writes ``benchmarks/results/target_laws.{json,md}``.
Usage: ``python benchmarks/target_laws.py --design paper=ARTIFACTS:configs/paper.toml
--design borinot=ARTIFACTS:configs/borinot.toml [--every 10]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aerogs_cli.artifacts import read_artifact  # noqa: E402
from aerogs_cli.core.config import load_config  # noqa: E402
from aerogs_cli.design.folder import load_design  # noqa: E402
from aerogs_cli.flight.export import ACK_MACRO, export_design  # noqa: E402
from aerogs_cli.flight.target import TARGET_FLAGS, build_target  # noqa: E402
from aerogs_cli.flight.target_check import check_target, flight_states  # noqa: E402
from target_report import machine, summary, triple, write_results  # noqa: E402

LAWS = (("scheduled", "scheduled"), ("hard switch", "hard-switch"), ("global", "global"),
        ("computed torque", "computed-torque"))  # fmt: skip



def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--design", action="append", required=True, help="NAME=ARTIFACTS:CONFIG")
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--work", type=Path, default=Path("/tmp/aerogs-target-laws"))
    args = ap.parse_args()
    res: dict = {"command": "python benchmarks/target_laws.py " + " ".join(f"--design {d}" for d in args.design)
                            + f" --every {args.every}",
                 "flags": " ".join(TARGET_FLAGS), "machine": machine(), "designs": {}}  # fmt: skip
    t_start = time.perf_counter()
    for spec in args.design:
        name, rest = spec.split("=", 1)
        folder, config = (Path(p) for p in rest.rsplit(":", 1))
        cfg = load_config(config)
        design = load_design(folder, allow_uncertified=True)
        ack = (ACK_MACRO,) if design.uncertified else ()
        states = flight_states(cfg, read_artifact(folder / "simulation.h5", "simulate"), args.every)
        entry = res["designs"][name] = {"folder": str(folder), "config": str(config), "certified": not design.uncertified,
                                        "states": int(len(states)), "laws": {}}  # fmt: skip
        for label, controller in LAWS:
            out = args.work / name / controller
            exp = export_design(design, out, controller=controller)
            law = entry["laws"][label] = {"export_tables_float": exp.total_float, "export_tables_double": exp.total_double}
            for precision in ("float", "double"):
                build = build_target(out, out / "cortex-m7", precision, defines=ack)
                t0 = time.perf_counter()
                run = check_target(build, out, states, mode="sequence")
                law[precision] = summary(run) | {"wall_s": time.perf_counter() - t0}
                print(name, label, precision, law[precision]["instructions"], law[precision]["stack_static"], flush=True)
    write_results(res, "target_laws", markdown, t_start)



def markdown(r: dict) -> str:
    lines = ["# Every exported law on a Cortex-M7 (emulated instruction counts), per design", "",
             f"Command: `{r['command']}`; compiler flags `arm-none-eabi-gcc {r['flags']}`; unicorn 2.1.4 (Cortex-M7 "
             f"model, Thumb); load average {r['machine']['load_average_at_start'][0]:.1f} at start (instruction counts "
             "do not depend on the load). Instructions: architecturally executed, inside `aerogs_step`; lookup: inside "
             "`aerogs_lookup`. Each design's own run (`simulation.h5`), every state stepped in order, one vehicle state "
             "carried through; every step compared with the x86 build of the same export.", ""]  # fmt: skip
    for name, d in r["designs"].items():
        lines += [f"## {name} ({d['config']}, {'certified' if d['certified'] else 'NOT certified'}; {d['states']} states)",
                  "", "| law | precision | instructions per step, median / p99 / max | of which lookup | stack static "
                  "worst case / measured (B) | flash / RAM (KB) | tables (KB) | vs x86 (max rel. command diff.) |",
                  "|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for label, law in d["laws"].items():
            for p in ("float", "double"):
                s = law[p]
                lines.append(f"| {label} | {p} | {triple(s['instructions'])} | {triple(s['lookup'])} | {s['stack_static']} / "
                             f"{s['stack_measured_max']} | {s['flash'] / 1024:.1f} / {s['ram'] / 1024:.1f} | "
                             f"{s['tables'] / 1024:.1f} | {s['max_rel_error_vs_x86']:.2g} (tol. {s['tolerance']:g}) |")  # fmt: skip
        lines.append("")
    lines += [f"Wall time of the benchmark: {r['wall_s']:.0f} s.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
