"""The online law as flight code: per-step cost in C, equality with Python, compiled loop.

On the paper design (``artifacts/paper/``, built by ``aerogs run -c configs/paper.toml
--until tune``), this 2-core machine, all in one run:

1. per-step cost in C (double and float, gcc -O2) of the scheduled law (each lookup),
   hard switching, the global model, exact computed torque, the law without lookup and
   the lookup alone, timed inside C over the states of the paper run; the Python
   ``FlightController.step`` of the same laws on the same states; the plant's RK4 step
   in C and with Pinocchio;
2. equality: the C law's rotor commands and joint torques against the Python law's on
   every state of the paper run (double, float); the compiled closed loop against the
   Python/Pinocchio loop on the paper scenario;
3. Monte Carlo 100 x 30 s with the compiled engine (threads) against the Python engine
   (measured on ``--python-runs`` runs, extrapolated to 100 on 2 workers, so labelled);
4. table sizes of the export and the samples visited by the lookup.

Writes ``benchmarks/results/compiled.{json,md}``.
Usage: ``python benchmarks/compiled.py [--python-runs 8]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aerogs_cli.flight import CDesign, CFlightController, load_runtime, read_design_artifacts  # noqa: E402
from aerogs_cli.flight.closed_loop import c_design_for  # noqa: E402
from aerogs_cli.flight.export import export_design  # noqa: E402
from aerogs_cli.core.config import load_config  # noqa: E402
from aerogs_cli.airframe.actuation import Actuation  # noqa: E402
from aerogs_cli.design.online import FlightController  # noqa: E402
from aerogs_cli.design.folder import design_of  # noqa: E402
from aerogs_cli.airframe import PinocchioPlant  # noqa: E402
from aerogs_cli.simulation import simulate  # noqa: E402
from aerogs_cli.validation.checks import mc_scenarios, monte_carlo  # noqa: E402

OUT = ROOT / "benchmarks" / "results"
ART = ROOT / "artifacts" / "paper"


def c_cost(design: CDesign, what: int, states, reps: int, ct=(0.0, 0.0), h=5e-4) -> float:
    """Mean microseconds per call, timed inside C (see ``ag_bench`` in runtime.c)."""
    rt = design.runtime
    dt = design.dtype
    arrs = [np.ascontiguousarray(a, dtype=dt) for a in states]
    st = design.new_states(1)
    chk = rt.ffi.new("double *")
    p = design.ptr
    best = np.inf
    for _ in range(3):  # best of three passes (the machine is shared)
        s = rt.lib.ag_bench(design.struct, st, what, len(arrs[0]), reps, *(p(a) for a in arrs), ct[0], ct[1], h, chk)
        best = min(best, s)
    return best * 1e6


def py_cost(fc, states, n=600) -> float:
    rows = np.linspace(0, len(states[0]) - 1, n).astype(int)
    for i in rows[:30]:
        fc.step(*(a[i] for a in states))
    t0 = time.perf_counter()
    for i in rows:
        fc.step(*(a[i] for a in states))
    return (time.perf_counter() - t0) / len(rows) * 1e6


def generated_ops() -> dict[str, dict[str, int]]:
    """Floating-point operations of each generated C function (dynamics.inc): multiplies,
    additions and subtractions (unary minus included), divisions, sin/cos calls."""
    import re

    text = (ROOT / "aerogs_cli" / "flight" / "c" / "dynamics.inc").read_text()
    out = {}
    for m in re.finditer(r"static void (ag_\w+)\(.*?\)\n\{(.*?)\n\}", text, flags=re.S):
        body = re.sub(r"AG_LIT\(([^)]*)\)", r"\1", m.group(2))
        body = re.sub(r"\b\w+\[\d+\]", "v", body)  # array indices are not arithmetic
        body = re.sub(r"\d+\.\d+(e-?\d+)?", "c", body)  # literals (their signs and exponents)
        trig = len(re.findall(r"AG_(SIN|COS)\(", body))
        out[m.group(1)] = {"mul": body.count("*"), "add": body.count("+") + body.count("-"), "div": body.count("/"),
                           "trig": trig}  # fmt: skip
    return out


def law_ops(gen: dict, k: int, K: int, packed: bool) -> dict[str, dict[str, int]]:
    """Operation counts per control step of each law (the C code, counted by hand from
    aerogs_law.c and runtime.c; gravity, M and N from the generated code)."""
    nm = 21 if packed else 36
    filt = {"mul": 6, "add": 12, "div": 0, "trig": 0}
    act = {"mul": 8 + 16 + 16, "add": 4 + 12 + 12, "div": 3, "trig": 4}  # B^-1, allocation, back to u
    blend = {"mul": k * (3 * nm + 6) + 1 * k, "add": k * (3 * nm + 6) + 3 * 36 + 18 + 12, "div": k, "trig": 0}
    G = gen["ag_gravity"]

    def tot(*parts):
        return {key: sum(p[key] for p in parts) for key in ("mul", "add", "div", "trig")}

    ct_law = {"mul": 36 + 12, "add": 36 + 24, "div": 0, "trig": 0}
    return {
        "law without lookup (filter, blend of k, G, actuation)": tot(filt, blend, G, act),
        "computed torque (filter, M, N, M y + N, actuation)": tot(filt, gen["ag_mass_matrix"], gen["ag_bias_forces"], ct_law, act),
        "centroid lookup (K x 6-D key, dynamics)": {"mul": K * 6 + 6, "add": K * 12 + 6, "div": 6 + 4, "trig": 0},
    }  # fmt: skip


def rel(a, b) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--python-runs", type=int, default=8, help="Monte Carlo runs flown by the Python engine")
    args = ap.parse_args()
    cfg = load_config(ROOT / "configs" / "paper.toml")
    arts = read_design_artifacts(ART)
    T, dt = cfg.tune.T, 1.0 / cfg.simulate.control_rate
    res: dict = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "cc": "cc -O2",
                             "load_average_at_start": os.getloadavg()}}  # fmt: skip

    # the paper run, compiled and Python/Pinocchio
    bc = {n: design_of(**arts).controller(n, cfg) for n in ("scheduled", "hard-switch", "global", "computed-torque")}
    runs, walls = {}, {}
    for engine in ("compiled", "python"):
        sim = cfg.simulate.model_copy(update={"engine": engine})
        t0 = time.perf_counter()
        runs[engine] = simulate(cfg.model, bc["scheduled"].controller, cfg.scenario, sim, k=bc["scheduled"].k, T=T)
        walls[engine] = time.perf_counter() - t0
    a, b = runs["compiled"], runs["python"]
    res["paper_loop"] = {
        "wall_compiled_s": walls["compiled"], "wall_python_s": walls["python"],
        "max_abs_dq": float(np.max(np.abs(a.q - b.q))), "max_abs_dqd": float(np.max(np.abs(a.qd - b.qd))),
        "max_rel_thrust": rel(a.rotor_thrust, b.rotor_thrust), "max_abs_du": float(np.max(np.abs(a.u - b.u))),
        "same_clusters": bool(np.array_equal(np.sort(a.neighbors, 1), np.sort(b.neighbors, 1))),
    }  # fmt: skip
    print("paper loop", res["paper_loop"], flush=True)

    # states of the paper run: measured q, qd (true, as logged), reference, declared payload
    from aerogs_cli.simulation import reference

    qdd = reference(cfg.scenario, b.t)[2]
    states = (b.q, b.qd, b.q_des, b.qd_des, qdd, b.payload_declared)

    # equality of the C step with FlightController on every state of the paper run
    eq = {}
    for prec in ("double", "float"):
        law = bc["scheduled"].controller
        fc_py = FlightController(law, Actuation(cfg.model), T, dt)
        fc_c = CFlightController(CDesign(c_design_for(law, cfg.model, saturation=True, T=T, dt=dt).tables,
                                         load_runtime(prec)))  # fmt: skip
        worst, diff_clusters, n = 0.0, 0, len(b.t)
        for i in range(n):
            args_i = [s_[i] for s_ in states]
            p_, c_ = fc_py.step(*args_i), fc_c.step(*args_i)
            if not np.array_equal(np.sort(p_.clusters), np.sort(c_.clusters)):
                diff_clusters += 1
                continue
            ref = np.r_[p_.rotor_thrusts, p_.joint_torques]
            worst = max(worst, rel(np.r_[c_.rotor_thrusts, c_.joint_torques], ref))
        eq[prec] = {"states": n, "steps_with_other_clusters": diff_clusters, "max_rel_command_error": worst,
                    "lookup": fc_c.diagnostics()}  # fmt: skip
        print("equality", prec, eq[prec], flush=True)
    res["law_equality"] = eq

    # per-step cost, C (timed in C) and Python
    cost = {}
    n_rows = 3000
    rows = np.linspace(0, len(b.t) - 1, n_rows).astype(int)
    st = tuple(s_[rows] for s_ in states)
    lookups = ("dynamics", "samples", "centroids")
    for prec in ("double", "float"):
        rt = load_runtime(prec)
        c = {}
        for lk in lookups:
            cfg_l = cfg.model_copy(update={"scheduler": cfg.scheduler.model_copy(update={"lookup": lk})})
            law = design_of(**arts).controller("scheduled", cfg_l).controller
            d = CDesign(c_design_for(law, cfg.model, saturation=True, T=T, dt=dt).tables, rt)
            c[f"scheduled ({lk} lookup)"] = c_cost(d, 0, st, 3)
            c[f"lookup alone ({lk})"] = c_cost(d, 1, st, 3)
        for name in ("hard-switch", "global"):
            d = CDesign(c_design_for(bc[name].controller, cfg.model, saturation=True, T=T, dt=dt).tables, rt)
            c[name] = c_cost(d, 0, st, 3)
        d = CDesign(c_design_for(bc["scheduled"].controller, cfg.model, saturation=True, T=T, dt=dt).tables, rt)
        c["law without lookup (4 clusters fixed)"] = c_cost(d, 2, st, 10)
        ct = bc["computed-torque"].controller
        c["computed torque (generated M, N)"] = c_cost(d, 3, st, 10, ct=(ct.kp, ct.kd))
        u_hover = np.tile([60.0, 0.0, 0.0, 0.0, 0.5, -0.5], (n_rows, 1))
        c["plant RK4 step (4 forward dynamics)"] = c_cost(d, 4, (st[0], st[1], u_hover, np.zeros((n_rows, 6)), st[4], st[5]), 3)
        cost[prec] = c
        print("C cost", prec, c, flush=True)
    py = {}
    for name, bcn in bc.items():
        py[name] = py_cost(FlightController(bcn.controller, Actuation(cfg.model), T, dt), states)
    plant = PinocchioPlant(cfg.model)
    plant.set_payload(b.payload[0])
    t0 = time.perf_counter()
    for i in rows[:1000]:
        plant.integrate(b.q[i], b.qd[i], np.array([60.0, 0, 0, 0, 0.5, -0.5]), np.zeros(6), 5e-4, 1)
    py["plant RK4 step (Pinocchio aba)"] = (time.perf_counter() - t0) / 1000 * 1e6
    cost["python"] = py
    print("Python cost", py, flush=True)
    res["step_cost_us"] = cost

    # Monte Carlo: compiled engine (threads) vs Python engine on a subset
    v = cfg.validation
    scen = mc_scenarios(cfg, v.mc_scenarios, v.mc_duration, v.mc_seed)
    built = bc["scheduled"]
    t0 = time.perf_counter()
    mc_c = monte_carlo(cfg, built, scen, n_jobs=1)
    wall_c = time.perf_counter() - t0
    k = args.python_runs
    cfg_py = cfg.model_copy(update={"simulate": cfg.simulate.model_copy(update={"engine": "python"})})
    t0 = time.perf_counter()
    mc_p = monte_carlo(cfg_py, built, scen[:k], n_jobs=1)
    wall_p = time.perf_counter() - t0
    per_run = wall_p / k
    est_100 = per_run * len(scen) / 2  # two workers
    res["monte_carlo"] = {
        "runs": len(scen), "duration_s": v.mc_duration, "wall_compiled_s": wall_c, "threads": os.cpu_count(),
        "python_runs_measured": k, "python_wall_measured_s": wall_p,
        "python_wall_100_on_2_workers_extrapolated_s": est_100, "speedup_vs_extrapolated": est_100 / wall_c,
        "diverged_compiled": int(mc_c.diverged.sum()),
        "joint_rmse_p50_compiled": float(np.nanpercentile(mc_c.rmse[:, 4:6], 50)),
        "max_rel_rmse_diff_on_python_subset": float(np.max(np.abs(mc_c.rmse[:k] - mc_p.rmse) / np.abs(mc_p.rmse))),
    }  # fmt: skip
    print("MC", res["monte_carlo"], flush=True)

    gen = generated_ops()
    tab = c_design_for(bc["scheduled"].controller, cfg.model, saturation=True, T=T, dt=dt).tables
    res["ops"] = {"generated": gen, "per_step": law_ops(gen, tab.k, tab.n_clusters, tab.symmetric)}

    # export sizes
    from aerogs_cli.design.folder import load_design

    ex = export_design(load_design(ART, allow_uncertified=True), Path("/tmp") / "aerogs-bench-export")
    res["export"] = {"tables": {t.name: {"shape": t.shape, "double": t.bytes_double, "float": t.bytes_float} for t in ex.tables},
                     "total_double": ex.total_double, "total_float": ex.total_float, "state_bytes": ex.state_bytes,
                     "capacities": ex.capacities}  # fmt: skip

    # aerogs simulate, paper scenario, wall including start-up and figures
    walls = {}
    for engine in ("compiled", "python"):
        t0 = time.perf_counter()
        subprocess.run(["aerogs", "simulate", "-c", str(ROOT / "configs" / "paper.toml"), "--artifacts", str(ART),
                        "--engine", engine], check=True, capture_output=True)  # fmt: skip
        walls[engine] = time.perf_counter() - t0
    res["aerogs_simulate_wall_s"] = walls
    print("simulate CLI", walls, flush=True)

    OUT.mkdir(parents=True, exist_ok=True)
    res["machine"]["load_average_at_end"] = os.getloadavg()
    (OUT / "compiled.json").write_text(json.dumps(res, indent=2, default=float))
    (OUT / "compiled.md").write_text(markdown(res))
    print(markdown(res))


def markdown(r: dict) -> str:
    c, py = r["step_cost_us"], r["step_cost_us"]["python"]
    la0, la1 = r["machine"]["load_average_at_start"][0], r["machine"]["load_average_at_end"][0]
    lines = [f"Machine: {r['machine']['cpus']} cores, shared; 1-minute load average {la0:.1f} at start, {la1:.1f} at end.", "",
             "| per control step | C double [us] | C float [us] | Python [us] |", "|---|---:|---:|---:|"]
    pymap = {"scheduled (dynamics lookup)": "scheduled", "hard-switch": "hard-switch", "global": "global",
             "computed torque (generated M, N)": "computed-torque", "plant RK4 step (4 forward dynamics)": "plant RK4 step (Pinocchio aba)"}  # fmt: skip
    for name in c["double"]:
        p = py.get(pymap.get(name, ""), None)
        lines.append(f"| {name} | {c['double'][name]:.2f} | {c['float'][name]:.2f} | {'' if p is None else f'{p:.0f}'} |")
    pl, mc = r["paper_loop"], r["monte_carlo"]
    eq = r["law_equality"]
    lines += [
        "",
        f"Paper scenario closed loop: compiled {pl['wall_compiled_s']:.2f} s, Python/Pinocchio {pl['wall_python_s']:.2f} s; "
        f"max |q_c - q_py| {pl['max_abs_dq']:.1e}, |qd| {pl['max_abs_dqd']:.1e}, rotor thrust {pl['max_rel_thrust']:.1e} relative; "
        f"same clusters: {pl['same_clusters']}.",
        f"C step vs Python FlightController on the {eq['double']['states']} states of the paper run: double "
        f"{eq['double']['max_rel_command_error']:.1e}, float {eq['float']['max_rel_command_error']:.1e} (largest command "
        f"error / largest command of the step); steps with other clusters: {eq['double']['steps_with_other_clusters']} "
        f"(double), {eq['float']['steps_with_other_clusters']} (float); lookup visited at most "
        f"{eq['double']['lookup']['visited_max']} samples, exhaustive scans {eq['double']['lookup']['exhaustive']}.",
        f"Monte Carlo {mc['runs']} x {mc['duration_s']:.0f} s, compiled, {mc['threads']} threads: {mc['wall_compiled_s']:.1f} s wall; "
        f"Python engine {mc['python_wall_measured_s']:.1f} s for {mc['python_runs_measured']} runs -> "
        f"{mc['python_wall_100_on_2_workers_extrapolated_s']:.0f} s for 100 on 2 workers (extrapolated), ratio "
        f"{mc['speedup_vs_extrapolated']:.0f}x; diverged {mc['diverged_compiled']}; joint RMSE p50 {mc['joint_rmse_p50_compiled']:.4g} rad; "
        f"largest relative RMSE difference to the Python runs {mc['max_rel_rmse_diff_on_python_subset']:.1e}.",
        f"`aerogs simulate -c configs/paper.toml` wall (start-up, run, figures): compiled {r['aerogs_simulate_wall_s']['compiled']:.2f} s, "
        f"python {r['aerogs_simulate_wall_s']['python']:.2f} s.",
        "",
        "| export table | shape | double [B] | float [B] |", "|---|---|---:|---:|",
    ]  # fmt: skip
    for name, t in r["export"]["tables"].items():
        lines.append(f"| {name} | {'x'.join(map(str, t['shape']))} | {t['double']} | {t['float']} |")
    ex = r["export"]
    lines.append(f"| **total** | | **{ex['total_double']}** | **{ex['total_float']}** |")
    lines.append(f"\nPer-vehicle state (working memory): {ex['state_bytes']['double']} B double, {ex['state_bytes']['float']} B float.")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
