"""Wall time of the whole pipeline for a URDF airframe next to the paper airframe's.

Runs ``aerogs run -c CONFIG`` for each config into a fresh temporary folder, in
alternation (``--repeats`` rounds), and records the total wall time, each stage's
``elapsed_s`` (from its artifact) and the machine's load average around each run.
Default pair: ``configs/borinot.toml`` (Borinot URDF) and
``tests/certified.toml`` (the paper airframe at the same sizes: 7 x 7 joint grid, K = 12,
the same GA, calibration and validation sizes).  The two differ in the airframe and the
payload grid (5 payloads each); both fly the compiled engine (Borinot's C law over its
model tables, the paper's over its generated dynamics).

Usage (repository root, virtualenv active)::

    python benchmarks/airframe.py                      # borinot vs certified, 1 round
    python benchmarks/airframe.py --repeats 2 --also configs/paper.toml

Writes ``benchmarks/results/airframe.json`` and ``benchmarks/results/airframe.md``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
STAGES = ("sample", "elbow", "cluster", "bound", "tune", "validate", "simulate")
FILES = {"sample": "samples.h5", "elbow": "elbow.h5", "cluster": "clusters.h5", "bound": "bounds.h5",
         "tune": "gains.h5", "validate": "validation.h5", "simulate": "simulation.h5"}  # fmt: skip


def _load() -> float:
    return os.getloadavg()[0]


def run_once(config: Path) -> dict:
    with tempfile.TemporaryDirectory(prefix="aerogs-airframe-bench-") as tmp:
        load0 = _load()
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "aerogs_cli", "run", "-c", str(config), "--artifacts", tmp],
                             cwd=ROOT, capture_output=True, text=True)  # fmt: skip
        wall = time.perf_counter() - t0
        stages = {}
        for s in STAGES:
            p = Path(tmp) / FILES[s]
            if p.exists():
                with h5py.File(p, "r") as f:
                    stages[s] = float(f.attrs.get("elapsed_s", float("nan")))
        verdict = "PASSED" if "PASSED" in res.stdout else ("FAILED" if "FAILED" in res.stdout else "?")
        return {"config": str(config.relative_to(ROOT)), "exit_code": res.returncode, "wall_s": wall,
                "stages_s": stages, "load_before": load0, "load_after": _load(), "validate": verdict}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--urdf", default="configs/borinot.toml")
    ap.add_argument("--paper", default="tests/certified.toml")
    ap.add_argument("--also", action="append", default=[], help="further configs to time in the same rounds")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--name", default="airframe")
    args = ap.parse_args()
    configs = [ROOT / args.urdf, ROOT / args.paper] + [ROOT / a for a in args.also]
    runs = []
    for r in range(args.repeats):
        for c in configs:
            out = run_once(c)
            out["round"] = r
            runs.append(out)
            print(f"{out['config']}: {out['wall_s']:.1f} s, exit {out['exit_code']}, validate {out['validate']}, "
                  f"load {out['load_before']:.1f} -> {out['load_after']:.1f}", flush=True)  # fmt: skip
    RESULTS.mkdir(parents=True, exist_ok=True)
    meta = {"date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), "cpus": os.cpu_count(),
            "python": sys.version.split()[0]}  # fmt: skip
    (RESULTS / f"{args.name}.json").write_text(json.dumps({"meta": meta, "runs": runs}, indent=2) + "\n")
    lines = [f"# Pipeline wall time: URDF airframe vs paper airframe ({meta['date']}, {meta['cpus']} cores)", "",
             "Load = 1-minute load average before -> after the run (a shared machine; compare rows of one round).", "",
             "| round | config | exit | validate | wall (s) | " + " | ".join(STAGES) + " | load |",
             "|---|---|---|---|---|" + "---|" * len(STAGES) + "---|"]  # fmt: skip
    for o in runs:
        cells = [f"{o['stages_s'].get(s, float('nan')):.1f}" for s in STAGES]
        lines.append(f"| {o['round']} | {o['config']} | {o['exit_code']} | {o['validate']} | {o['wall_s']:.1f} | "
                     + " | ".join(cells) + f" | {o['load_before']:.1f} -> {o['load_after']:.1f} |")  # fmt: skip
    by = {}
    for o in runs:
        by.setdefault(o["round"], {})[o["config"]] = o["wall_s"]
    lines.append("")
    for r, d in by.items():
        u, p = d.get(args.urdf), d.get(args.paper)
        if u and p:
            lines.append(f"Round {r}: {args.urdf} / {args.paper} = {u / p:.2f}x wall time.")
    (RESULTS / f"{args.name}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
