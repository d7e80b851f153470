"""Per-step online cost of each controller: the paper's claim as a measured ratio.

Times :meth:`FlightController.step` (velocity filter + control law + actuation, one
vehicle) for each law on 2,000 states of the logged paper-scenario run
(``artifacts/paper/simulation.h5``), and counts the floating-point operations of the
model terms each law evaluates online, from the generated dynamics code
(``aerogs_cli/airframe/_generated.py``): gravity G for the scheduled law, M and N for
computed torque.  Writes ``benchmarks/results/controllers.{json,md}``.

Usage: ``python benchmarks/controllers.py`` (after ``aerogs run -c configs/paper.toml``).
"""

from __future__ import annotations

import ast
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aerogs_cli.artifacts import read_artifact  # noqa: E402
from aerogs_cli.core.config import load_config  # noqa: E402
from aerogs_cli.core.registry import CONTROLLERS  # noqa: E402
from aerogs_cli.design.folder import load_design  # noqa: E402
from aerogs_cli.simulation import reference  # noqa: E402

OUT = ROOT / "benchmarks" / "results"


def op_counts() -> dict[str, int]:
    """Arithmetic operations (binary ops, unary minus, sin/cos calls) per generated function."""
    tree = ast.parse((ROOT / "aerogs_cli" / "airframe" / "_generated.py").read_text())
    counts = {}
    for fn in (n for n in tree.body if isinstance(n, ast.FunctionDef)):
        c = 0
        for node in ast.walk(fn):
            if isinstance(node, ast.BinOp):
                # x**2 is one multiply; larger integer powers are counted as their multiplies
                if isinstance(node.op, ast.Pow) and isinstance(node.right, ast.Constant) and isinstance(node.right.value, int):
                    c += max(1, node.right.value - 1)
                else:
                    c += 1
            elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
                c += 1
            elif isinstance(node, ast.Call) and getattr(node.func, "attr", "") in ("sin", "cos"):
                c += 1
        counts[fn.name] = c
    return counts


def main() -> None:
    cfg = load_config(ROOT / "configs" / "paper.toml")
    A = ROOT / "artifacts" / "paper"
    design = load_design(A)  # the law's constants, T included, come from the design folder
    sim = read_artifact(A / "simulation.h5", "simulate")
    rows = np.linspace(0, len(sim["t"]) - 1, 2000).astype(int)
    qdd = reference(cfg.scenario, sim["t"][rows])[2]
    results = {}
    for name in CONTROLLERS:  # every registered controller
        fc = design.flight_controller(name, control_rate=cfg.simulate.control_rate, saturation=True)
        for j, i in enumerate(rows[:50]):  # warm up caches
            fc.step(sim["q"][i], sim["qd"][i], sim["q_des"][i], sim["qd_des"][i], qdd[j], sim["payload_declared"][i])
        times = []
        for j, i in enumerate(rows):
            t0 = time.perf_counter()
            fc.step(sim["q"][i], sim["qd"][i], sim["q_des"][i], sim["qd_des"][i], qdd[j], sim["payload_declared"][i])
            times.append(time.perf_counter() - t0)
        t = np.asarray(times) * 1e6
        results[name] = {"mean_us": float(t.mean()), "median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99))}
        print(name, results[name], flush=True)
    ops = op_counts()
    sched_model = ops["gravity"]
    ct_model = ops["mass_matrix"] + ops["bias_forces"]
    k = cfg.scheduler.k_neighbors
    blend = k * (3 * 36 + 6) * 2 + 3 * 36 * 2  # weighted sums of M_hat, Kp', Kd', N_hat and three 6x6 products
    ct_extra = 36 * 2  # M y
    out = {
        "per_step": results,
        "ratio_computed_torque_over_scheduled": results["computed-torque"]["mean_us"] / results["scheduled"]["mean_us"],
        "generated_ops": ops,
        "online_model_ops": {"scheduled (G + blend)": sched_model + blend, "computed-torque (M + N + M y)": ct_model + ct_extra},
        "machine": {"python": platform.python_version(), "cpus": __import__("os").cpu_count()},
    }
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "controllers.json").write_text(json.dumps(out, indent=2))
    lines = ["| controller | mean [us/step] | median | p99 |", "|---|---:|---:|---:|"]
    lines += [f"| {n} | {r['mean_us']:.0f} | {r['median_us']:.0f} | {r['p99_us']:.0f} |" for n, r in results.items()]
    lines += ["", f"computed torque / scheduled, mean time per step: {out['ratio_computed_torque_over_scheduled']:.2f}", "",
              "| online model arithmetic (generated code) | operations per step |", "|---|---:|",
              f"| scheduled: G + blending of {k} clusters | {sched_model + blend} |",
              f"| computed torque: M + N + M y | {ct_model + ct_extra} |"]  # fmt: skip
    (OUT / "controllers.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
