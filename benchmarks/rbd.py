"""Rigid-body algorithms in C over model tables, against the generated paper dynamics and Pinocchio.

All in one run on this machine:

1. per-call cost of N (RNEA), G (gradient of the potential energy), M (CRBA) and forward dynamics
   (ABA; also CRBA + RNEA + Cholesky) in C over model tables, timed inside C; the same
   quantities from the generated paper dynamics (``dynamics.inc``, timed inside C); and
   Pinocchio's ``nonLinearEffects``, ``computeGeneralizedGravity``, ``crba``, ``aba``
   called from Python (one state per call, the Python call included) -- for the paper
   airframe and the two published URDF airframes in ``tests/data/``;
2. on a paper design (``--design``, default ``artifacts/paper``): the law's full step with
   gravity online and the plant's RK4 step, generated vs table path (timed inside C);
   the compiled closed loop on the config's scenario, table path vs generated path (max
   difference of q); Monte Carlo 100 x 30 s with the compiled engine, generated vs
   table path, wall time on the host's threads.

The machine's load average is recorded before and after. Writes
``benchmarks/results/rbd.{json,md}``.
Usage: ``python benchmarks/rbd.py [--design artifacts/paper] [--config configs/paper.toml] [--mc 100]``.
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pinocchio as pin  # noqa: E402

from aerogs_cli.flight import load_runtime, read_design_artifacts  # noqa: E402
from aerogs_cli.flight.closed_loop import c_design_for, simulate_compiled  # noqa: E402
from aerogs_cli.flight.model_tables import paper_tables, tables_from_pinocchio  # noqa: E402
from aerogs_cli.flight.rbd import CModel  # noqa: E402
from aerogs_cli.flight.tables import model_params  # noqa: E402
from aerogs_cli.core.config import load_config  # noqa: E402
from aerogs_cli.design.folder import design_of  # noqa: E402
from aerogs_cli.airframe import PinocchioPlant  # noqa: E402
from aerogs_cli.simulation.simulator import batch_inputs  # noqa: E402
from aerogs_cli.validation.checks import mc_scenarios  # noqa: E402

OUT = ROOT / "benchmarks" / "results"
DATA = ROOT / "tests" / "data"
WHAT = {"N (RNEA)": 0, "G": 1, "M (CRBA)": 2, "qdd (ABA)": 3, "qdd (CRBA + Cholesky)": 4}
GENERATED = {"N (RNEA)": 10, "G": 11, "M (CRBA)": 12, "qdd (ABA)": 13}


def states(n_dof: int, n: int = 500, seed: int = 0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.2, 1.2, (n, n_dof))
    qd = rng.normal(size=(n, n_dof))
    tau = rng.normal(0, 10, (n, n_dof))
    pay = np.column_stack([rng.uniform(0, 1, n), rng.uniform(0.02, 0.3, (n, 3))])
    return q, qd, tau, pay


def c_cost(cm: CModel, what: int, st, params, reps=200) -> float:
    """Mean microseconds per call inside C, best of three passes."""
    rt = cm.runtime
    ffi = rt.ffi
    arrs = [np.ascontiguousarray(a, dtype=float) for a in st]
    p12 = np.ascontiguousarray(params, dtype=float)
    chk = ffi.new("double *")
    buf = [ffi.from_buffer("double[]", a) for a in (*arrs, p12)]
    best = np.inf
    for _ in range(3):
        s = rt.lib.ag_bench_rbd(cm.struct, buf[4], what, len(arrs[0]), reps, cm.n, buf[0], buf[1], buf[2], buf[3], chk)
        best = min(best, s)
    return best * 1e6


def pin_cost(model, perm_q, st, reps=3) -> dict[str, float]:
    """Microseconds per Pinocchio call from Python (one state per call)."""
    data = model.createData()
    q, qd, tau, _ = st
    qp, vp, tp = q[:, perm_q], qd[:, perm_q], tau[:, perm_q]
    calls = {
        "N (RNEA)": lambda i: pin.nonLinearEffects(model, data, qp[i], vp[i]),
        "G": lambda i: pin.computeGeneralizedGravity(model, data, qp[i]),
        "M (CRBA)": lambda i: pin.crba(model, data, qp[i]),
        "qdd (ABA)": lambda i: pin.aba(model, data, qp[i], vp[i], tp[i]),
    }
    out = {}
    for name, f in calls.items():
        best = np.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            for i in range(len(q)):
                f(i)
            best = min(best, (time.perf_counter() - t0) / len(q))
        out[name] = best * 1e6
    return out


def held_root_model(path: Path):
    root = pin.JointModelComposite(pin.JointModelPZ())
    for j in (pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()):
        root.addJoint(j)
    return pin.buildModelFromUrdf(str(path), root)


def urdf_tables(path: Path, frame: str):
    ff = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    f = ff.frames[ff.getFrameId(frame)]
    return tables_from_pinocchio(ff, payload_joint=int(f.parentJoint), payload_placement=f.placement)


def per_call(cfg) -> dict:
    rows = {}
    paper = CModel(paper_tables(cfg.model))
    st = states(6)
    params = model_params(cfg.model)
    counts = {"paper": instruction_counts(paper.tables, params, generated=True)}
    rows["paper: C tables"] = {k: c_cost(paper, w, st, params) for k, w in WHAT.items()}
    rows["paper: C generated"] = {k: c_cost(paper, w, st, params) for k, w in GENERATED.items()}
    plant = PinocchioPlant(cfg.model)
    rows["paper: Pinocchio (Python)"] = pin_cost(plant.pin_model, [0, 3, 2, 1, 4, 5], st)
    for name, path, frame in (("borinot", DATA / "borinot_flying_arm_2.urdf", "flying_arm_2__ee"),
                              ("hextilt", DATA / "hextilt_flying_arm_5.urdf", "flying_arm_5__gripper")):  # fmt: skip
        t = urdf_tables(path, frame)
        cm = CModel(t)
        s = states(t.n)
        counts[f"{name} (n = {t.n})"] = instruction_counts(t, params)
        rows[f"{name} (n = {t.n}): C tables"] = {k: c_cost(cm, w, s, params) for k, w in WHAT.items()}
        rows[f"{name} (n = {t.n}): Pinocchio (Python)"] = pin_cost(held_root_model(path), [0, 3, 2, 1, *range(4, t.n)], s)
    return rows, counts


def design_runs(cfg, design_dir: Path, n_mc: int) -> dict:
    arts = read_design_artifacts(design_dir)
    bc = design_of(**arts).controller("scheduled", cfg)
    tables = paper_tables(cfg.model)
    dt = 1.0 / cfg.simulate.control_rate
    out = {"gravity_online": bool(bc.controller.design.gravity_online)}
    # law step and plant step, inside C, on states near the scenario
    from aerogs_cli.simulation import reference
    from aerogs_cli.simulation.scenario import payload_at

    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, cfg.scenario.duration, 500))
    q_des, qd_des, qdd_des = reference(cfg.scenario, t)
    q = q_des + rng.normal(size=q_des.shape) * 0.02
    qd = qd_des + rng.normal(size=q_des.shape) * 0.2
    pay = payload_at(cfg.scenario, t)
    u = np.tile([60.0, 0.1, -0.1, 0.0, 1.0, -1.0], (len(t), 1))
    steps = {}
    for label, mt in (("generated", None), ("tables", tables)):
        d = c_design_for(bc.controller, cfg.model, saturation=cfg.simulate.saturation, T=bc.T, dt=dt, model_tables=mt)
        rt, ffi = d.runtime, d.runtime.ffi
        st = d.new_states(1)
        chk = ffi.new("double *")
        h = 1.0 / cfg.simulate.plant_rate

        def bench(what, args):
            arrs = [np.ascontiguousarray(a, float) for a in args]
            return min(rt.lib.ag_bench(d.struct, st, what, len(t), 50, *(d.ptr(a) for a in arrs), 0.0, 0.0, h, chk)
                       for _ in range(3)) * 1e6  # fmt: skip

        steps[label] = {"law step (scheduled, gravity online)": bench(0, (q, qd, q_des, qd_des, qdd_des, pay)),
                        "plant RK4 step": bench(4, (q, qd, u, np.zeros_like(u), qdd_des, pay))}  # fmt: skip
    out["steps_us"] = steps
    # closed loop on the config's scenario
    sim = cfg.simulate.model_copy(update={"engine": "compiled"})
    inp = batch_inputs([cfg.scenario], sim, [cfg.simulate.noise_seed])
    runs = {}
    for label, mt in (("generated", None), ("tables", tables)):
        t0 = time.perf_counter()
        runs[label] = simulate_compiled(cfg.model, bc.controller, inp, sim, k=max(bc.k, 1), T=bc.T, model_tables=mt)[0]
        out[f"scenario_wall_s_{label}"] = time.perf_counter() - t0
    a, b = runs["tables"], runs["generated"]
    out["scenario_max_dq"] = float(np.max(np.abs(a.q - b.q)))
    out["scenario_max_dqd"] = float(np.max(np.abs(a.qd - b.qd)))
    out["scenario_rel_du"] = float(np.max(np.abs(a.u - b.u)) / np.max(np.abs(b.u)))
    out["scenario_same_clusters"] = bool(np.array_equal(a.neighbors, b.neighbors))
    # Monte Carlo
    v = cfg.validation
    scen = mc_scenarios(cfg, n_mc, v.mc_duration, v.mc_seed)
    mc_sim = cfg.simulate.model_copy(update=dict(engine="compiled", noise_q=v.mc_noise_q, noise_qd=v.mc_noise_qd))
    inp = batch_inputs(scen, mc_sim, [v.mc_seed + i for i in range(n_mc)])
    mc = {}
    for label, mt in (("generated", None), ("tables", tables)):
        t0 = time.perf_counter()
        res = simulate_compiled(cfg.model, bc.controller, inp, mc_sim, k=max(bc.k, 1), T=bc.T, model_tables=mt)
        mc[label] = {"wall_s": time.perf_counter() - t0,
                     "diverged": sum(1 for r in res if not hasattr(r, "q"))}  # fmt: skip
        mc[label]["_q"] = [r.q[-1] for r in res if hasattr(r, "q")]
    dq = max(float(np.max(np.abs(x - y))) for x, y in zip(mc["tables"].pop("_q"), mc["generated"].pop("_q")))
    out["mc"] = mc
    out["mc_n"], out["mc_duration_s"] = n_mc, scen[0].duration
    out["mc_max_final_dq"] = dq
    return out


_COUNT_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include <math.h>
#define AEROGS_WITH_MASS_BIAS
#include "aerogs_rbd.c"
#include "dynamics.inc"
#include "tables.h"
/* what: 0 N, 1 G, 2 M, 3 qdd by ABA (tables); 10 N, 11 G, 12 M, 13 qdd by M, N, Cholesky (generated) */
int main(int argc, char **argv) /* argv: what, calls */
{
    const int what = argc > 2 ? atoi(argv[1]) : 0, reps = argc > 2 ? atoi(argv[2]) : 1, n = airframe.n;
    aerogs_real q[AEROGS_NV_MAX], qd[AEROGS_NV_MAX], tau[AEROGS_NV_MAX], out[AEROGS_NV_MAX * AEROGS_NV_MAX];
    aerogs_real p[16] = {%(params)s, 0.5, 0.1, 0.2, 0.15}, pay[4] = {0.5, 0.1, 0.2, 0.15}, L[36], y[6];
    double sum = 0.0;
    int r, k, i, j;
    for (r = 0; r < reps; ++r) {
        for (k = 0; k < n; ++k) { /* a new state per call, so that nothing is hoisted */
            q[k] = 0.3 * sin(0.7 * r + k);
            qd[k] = cos(0.3 * r + 2 * k);
            tau[k] = 5.0 * sin(0.2 * r - k);
        }
        switch (what) {
        case 0: aerogs_bias(&airframe, pay, q, qd, out); break;
        case 1: aerogs_gravity(&airframe, pay, q, out); break;
        case 2: aerogs_crba(&airframe, pay, q, out); break;
        case 3: aerogs_aba(&airframe, pay, q, qd, tau, out); break;
        case 10: ag_bias_forces(q, qd, p, out); break;
        case 11: ag_gravity(q, p, out); break;
        case 12: ag_mass_matrix(q, p, out); break;
        case 98: /* the driver alone (its states), subtracted from the others */
            for (k = 0; k < n; ++k) out[k] = q[k];
            break;
        default: /* M, N, Cholesky, as the generated plant */
            ag_mass_matrix(q, p, out);
            ag_bias_forces(q, qd, p, y);
            for (i = 0; i < 6; ++i) {
                for (j = 0; j <= i; ++j) {
                    aerogs_real s = out[6 * i + j];
                    for (k = 0; k < j; ++k) s -= L[6 * i + k] * L[6 * j + k];
                    L[6 * i + j] = i == j ? sqrt(s) : s / L[6 * j + j];
                }
            }
            for (i = 0; i < 6; ++i) {
                aerogs_real s = tau[i] - y[i];
                for (k = 0; k < i; ++k) s -= L[6 * i + k] * out[k];
                out[i] = s / L[6 * i + i];
            }
            for (i = 5; i >= 0; --i) {
                aerogs_real s = out[i];
                for (k = i + 1; k < 6; ++k) s -= L[6 * k + i] * out[k];
                out[i] = s / L[6 * i + i];
            }
        }
        for (k = 0; k < (what %% 10 == 2 ? n * n : n); ++k) sum += out[k];
    }
    printf("%%g\n", sum);
    return 0;
}
"""


def instruction_counts(tables, params, generated: bool = False) -> dict[str, int] | None:
    """Instructions per call (valgrind's callgrind, the difference of 2,000 and 1,000 calls,
    the state set-up of the driver included in both): independent of the machine's load."""
    import shutil
    import subprocess
    import tempfile

    from aerogs_cli.core.toolchain import CFLAGS, compiler
    from aerogs_cli.flight.build import C_DIR
    from aerogs_cli.flight.model_tables import render_c

    if shutil.which("valgrind") is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "tables.h").write_text(render_c(tables, "airframe"))
        (tmp / "main.c").write_text(_COUNT_MAIN % dict(params=", ".join(repr(float(v)) for v in params)))
        exe = tmp / "count"
        flags = [f for f in CFLAGS if f not in ("-shared", "-fPIC")]
        subprocess.run([*compiler(), *flags, "-I", str(C_DIR), "-I", str(tmp), "-o", str(exe), str(tmp / "main.c"), "-lm"],
                       check=True, capture_output=True)  # fmt: skip

        def refs(what, reps):
            p = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", str(exe), str(what),
                                str(reps)], capture_output=True, text=True, check=True)  # fmt: skip
            line = next(ln for ln in p.stderr.splitlines() if "Collected" in ln)
            return int(line.split()[-1].replace(",", ""))

        def per_call(w):
            return (refs(w, 2000) - refs(w, 1000)) / 1000.0

        base = per_call(98)
        whats = {k: w for k, w in WHAT.items() if w != 4}
        out = {"tables": {k: round(per_call(w) - base) for k, w in whats.items()}}
        if generated:
            out["generated"] = {k: round(per_call(w) - base) for k, w in GENERATED.items()}
        return out


# Borinot's six rotors (radius 0.185 m; spins and torque ratio of its published Gazebo model,
# hidro-iri/hidro_robots), thrust and joint torque limits as in its URDF and that model
_ANG = np.deg2rad([-90.0, 90.0, 30.0, 210.0, -30.0, 150.0])
BORINOT_ROTORS = dict(position=0.185 * np.column_stack([np.cos(_ANG), np.sin(_ANG)]),
                      spin=np.array([-1.0, 1.0, -1.0, 1.0, 1.0, -1.0]), k=0.016894178436859097, thrust_max=19.23,
                      joint_torque_max=2.5)  # fmt: skip


def urdf_monte_carlo(cfg, n_mc: int) -> dict:
    """Computed torque (exact model, the config's wn) in the compiled loop, 100 x 30 s: the
    paper airframe (generated dynamics) and Borinot (model tables, six rotors), on the same
    scenarios drawn over Borinot's envelope (joints +-0.5 rad, payload <= 0.2 kg, 3-8 cm)."""
    import dataclasses

    from aerogs_cli.flight import CDesign
    from aerogs_cli.flight.tables import law_tables
    from aerogs_cli.laws.base import ComputedTorque

    env = cfg.envelope.model_copy(update=dict(joint_low=-0.5, joint_high=0.5, mass_max=0.2, dims_low=(0.03, 0.03, 0.03),
                                              dims_high=(0.08, 0.08, 0.08)))  # fmt: skip
    c2 = cfg.model_copy(update={"envelope": env})
    v = cfg.validation
    scen = mc_scenarios(c2, n_mc, v.mc_duration, v.mc_seed)
    sim = cfg.simulate.model_copy(update=dict(engine="compiled", noise_q=v.mc_noise_q, noise_qd=v.mc_noise_qd))
    inp = batch_inputs(scen, sim, [v.mc_seed + i for i in range(n_mc)])
    law = ComputedTorque(cfg.model, cfg.simulate.computed_torque_wn)
    T, dt = cfg.tune.T, 1.0 / cfg.simulate.control_rate
    r = BORINOT_ROTORS
    A = np.vstack([np.ones(6), r["position"][:, 1], -r["position"][:, 0], -r["spin"] * r["k"]])
    borinot = dataclasses.replace(law_tables(law, cfg.model, saturation=True, T=T, dt=dt,
                                             model_tables=urdf_tables(DATA / "borinot_flying_arm_2.urdf", "flying_arm_2__ee")),
                                  alloc=A, alloc_inv=np.linalg.pinv(A), thrust_min=0.0, thrust_max=r["thrust_max"],
                                  joint_torque_max=r["joint_torque_max"])  # fmt: skip
    designs = {"paper (generated)": CDesign(law_tables(law, cfg.model, saturation=True, T=T, dt=dt)),
               "borinot (tables, 6 rotors)": CDesign(borinot)}  # fmt: skip
    out = {}
    for label, d in designs.items():
        t0 = time.perf_counter()
        res = simulate_compiled(cfg.model, law, inp, sim, k=1, T=T, design=d)
        ok = [x for x in res if hasattr(x, "q")]
        rmse = [float(np.sqrt(np.mean((x.q[:, 4:] - x.q_des[:, 4:]) ** 2))) for x in ok]
        out[label] = {"wall_s": time.perf_counter() - t0, "diverged": len(res) - len(ok),
                      "joint_rmse_median": float(np.median(rmse)) if rmse else None,
                      "saturated_fraction": float(np.mean([x.saturated.mean() for x in ok])) if ok else None}  # fmt: skip
    return {"n": n_mc, "duration_s": scen[0].duration, "wn": cfg.simulate.computed_torque_wn, "runs": out}


def markdown(res: dict) -> str:
    lines = ["# Rigid-body algorithms over model tables (C) vs generated dynamics vs Pinocchio", "",
             f"Command: `{res['command']}`", "",
             f"Machine: {res['machine']}; load average (1 min) {res['load_before']:.2f} before, "
             f"{res['load_after']:.2f} after (2 cores shared with other jobs: timings under load, compare "
             "the ratios within this one run).", "",
             "## Per call, one state (microseconds)", "",
             "C: gcc -O2, double, timed inside C over 500 random states with payloads (best of three passes). "
             "G over the tables: the gradient of the potential energy (O(n), no velocities). "
             "Pinocchio: one Python call per state (the call overhead included).", ""]  # fmt: skip
    cols = ["N (RNEA)", "G", "M (CRBA)", "qdd (ABA)", "qdd (CRBA + Cholesky)"]
    lines += ["| | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, row in res["per_call_us"].items():
        label = name.replace("qdd (ABA)", "qdd")
        cells = []
        for c in cols:
            if c in row:
                cells.append(f"{row[c]:.3f}")
            else:
                cells.append("")
        if name.endswith("C generated"):
            cells[3] = f"{row['qdd (ABA)']:.3f} (M, N, Cholesky)"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    counts = {k: v for k, v in res["instructions"].items() if v}
    if counts:
        lines += ["", "## Instructions per call (valgrind callgrind; independent of the load)", "",
                  "The same C, built with the library's flags, one state per call; the driver's own work subtracted.",
                  "", "| | N (RNEA) | G | M (CRBA) | qdd |", "|---|---|---|---|---|"]  # fmt: skip
        for name, c in counts.items():
            t = c["tables"]
            lines.append(f"| {name}: C tables | {t['N (RNEA)']:,} | {t['G']:,} | {t['M (CRBA)']:,} | "
                         f"{t['qdd (ABA)']:,} (ABA) |")  # fmt: skip
            if "generated" in c:
                g = c["generated"]
                lines.append(f"| {name}: C generated | {g['N (RNEA)']:,} | {g['G']:,} | {g['M (CRBA)']:,} | "
                             f"{g['qdd (ABA)']:,} (M, N, Cholesky) |")  # fmt: skip
    d = res.get("design")
    if d:
        lines += ["", f"## The paper design (`{res['design_dir']}`), generated vs table path", "",
                  f"Gravity online: {d['gravity_online']}.", "",
                  "| per call (us, inside C) | generated | tables | ratio |", "|---|---|---|---|"]  # fmt: skip
        for k in d["steps_us"]["generated"]:
            g, t = d["steps_us"]["generated"][k], d["steps_us"]["tables"][k]
            lines.append(f"| {k} | {g:.3f} | {t:.3f} | {t / g:.2f} |")
        g, t = d["mc"]["generated"]["wall_s"], d["mc"]["tables"]["wall_s"]
        lines += [
            f"| closed loop, config scenario (s wall) | {d['scenario_wall_s_generated']:.3f} | "
            f"{d['scenario_wall_s_tables']:.3f} | {d['scenario_wall_s_tables'] / d['scenario_wall_s_generated']:.2f} |",
            f"| Monte Carlo {d['mc_n']} x {d['mc_duration_s']:g} s, compiled engine (s wall) | {g:.2f} | {t:.2f} | "
            f"{t / g:.2f} |", "",
            f"Closed loop on the scenario, table path vs generated path: max |dq| {d['scenario_max_dq']:.1e}, "
            f"max |dqd| {d['scenario_max_dqd']:.1e}, max |du| / max |u| {d['scenario_rel_du']:.1e}, same clusters: "
            f"{d['scenario_same_clusters']}. Monte Carlo: diverged {d['mc']['generated']['diverged']} / "
            f"{d['mc']['tables']['diverged']}, max |dq| at the end of a run {d['mc_max_final_dq']:.1e}.",
        ]  # fmt: skip
    u = res.get("urdf_mc")
    if u:
        lines += ["", f"## A URDF airframe in the compiled loop: Monte Carlo {u['n']} x {u['duration_s']:g} s", "",
                  f"Exact computed torque (wn = {u['wn']:g} rad/s) in the compiled loop, the same scenarios drawn over "
                  "Borinot's envelope (joints +-0.5 rad, payload up to 0.2 kg, 3-8 cm), noise as validate's. The paper "
                  "airframe runs its generated dynamics (law and plant), Borinot its model tables (CRBA + RNEA in the law, "
                  "ABA in the plant) with its six rotors.", "",
                  "| airframe | wall (s) | ratio | diverged | joint RMSE median (rad) | steps saturated |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        base = next(iter(u["runs"].values()))["wall_s"]
        for label, r in u["runs"].items():
            rm = "" if r["joint_rmse_median"] is None else f"{r['joint_rmse_median']:.2e}"
            sf = "" if r["saturated_fraction"] is None else f"{100 * r['saturated_fraction']:.1f} %"
            lines.append(f"| {label} | {r['wall_s']:.2f} | {r['wall_s'] / base:.2f} | {r['diverged']} | {rm} | {sf} |")
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper.toml"))
    ap.add_argument("--design", default=str(ROOT / "artifacts" / "paper"))
    ap.add_argument("--mc", type=int, default=100)
    ap.add_argument("--name", default="rbd")
    args = ap.parse_args()
    cfg = load_config(args.config)
    load_runtime("double")
    res = {"command": "python benchmarks/rbd.py " + " ".join(sys.argv[1:]),
           "machine": f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
                      f"pinocchio {pin.__version__}",
           "load_before": os.getloadavg()[0]}  # fmt: skip
    res["per_call_us"], res["instructions"] = per_call(cfg)
    if Path(args.design, "gains.h5").exists():
        res["design_dir"] = args.design
        res["design"] = design_runs(cfg, Path(args.design), args.mc)
    res["urdf_mc"] = urdf_monte_carlo(cfg, args.mc)
    res["load_after"] = os.getloadavg()[0]
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{args.name}.json").write_text(json.dumps(res, indent=2))
    (OUT / f"{args.name}.md").write_text(markdown(res))
    print(markdown(res))


if __name__ == "__main__":
    main()
