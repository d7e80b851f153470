"""What the Cortex-M7 benchmarks (``target.py``, ``target_laws.py``, ``target_tree.py``)
share: one emulated run as a JSON-ready summary, the machine's description, and the
results written under ``benchmarks/results/`` as JSON and Markdown."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from typing import Callable

import numpy as np

from aerogs_cli.flight.target_check import TOLERANCE

OUT = Path(__file__).resolve().parents[1] / "benchmarks" / "results"


def summary(run) -> dict:
    """One ``check_target`` run: instructions (median / p99 / max, step and lookup),
    samples visited, stack, sizes, and the difference from the x86 build."""
    b = run.build
    return {
        "steps": int(len(run.instructions)), "mode": run.mode,
        "instructions": run.stats(), "lookup": run.stats("lookup"),
        "visited": [int(np.median(run.visited)), int(np.percentile(run.visited, 99)), int(run.visited.max())],
        "visited_max": int(run.visited.max()),
        "stack_measured_max": int(run.stack.max()), "stack_static": int(b.static_stack),
        "stack_path": b.stack_path, "flash": int(b.flash), "ram": int(b.ram), "tables": int(b.tables_bytes),
        "sections": b.sections, "max_rel_error_vs_x86": run.max_error, "tolerance": TOLERANCE[run.precision],
        "cluster_mismatches": int(run.cluster_mismatches),
    }  # fmt: skip


def machine() -> dict:
    """The host, and its load when the benchmark starts (counts do not depend on it)."""
    return {"python": platform.python_version(), "cpus": os.cpu_count(), "load_average_at_start": os.getloadavg()}


def triple(t) -> str:
    """``1,234 / 2,345 / 3,456``."""
    return " / ".join(f"{v:,}" for v in t)


def write_results(res: dict, stem: str, markdown: Callable[[dict], str], t_start: float) -> None:
    """Close ``res`` (wall time, load at the end) and write ``<stem>.json`` and ``<stem>.md``."""
    res["wall_s"] = time.perf_counter() - t_start
    res["machine"]["load_average_at_end"] = os.getloadavg()
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{stem}.json").write_text(json.dumps(res, indent=1, default=float) + "\n")
    text = markdown(res)
    (OUT / f"{stem}.md").write_text(text)
    print(text)
