"""Batched GA vs a straightforward one-GA-per-cluster pymoo baseline (time and J reached).

The baseline is what a user would write first: for each cluster, a pymoo ``Problem``
whose ``_evaluate`` gets the whole population at once (``elementwise=False``, i.e. one
``TuningProblem.subset([k]).evaluate(x[None])`` call per generation, not per candidate)
and returns ``F = J``; pymoo's ``GA`` with its default operators (random initial
population, tournament selection, SBX, polynomial mutation, duplicate elimination),
``pop_size = cfg.tune.population``, seed ``cfg.tune.seed + k``, run with
``pymoo.optimize.minimize`` for ``cfg.tune.generations`` generations after the initial
population (termination ``("n_gen", generations + 1)``, pymoo counts the initial
population as generation 1), one cluster after the other in one process.

On the same clusters (``--n-clusters`` evenly spaced among the K of clusters.h5) the
batched GA runs as the tune stage runs a chunk: ``BatchGA(...).run(problem.subset(idx),
cfg.tune.seed + idx, MaxGenerations(cfg.tune.generations))``.  Both subset runs are in
this one process with ``--threads`` BLAS threads (default 1, as in each tune worker).
The baseline's time for all K clusters is an extrapolation (subset time x K / n).
Finally the whole ``tune`` stage (``run_stage``, K clusters, ``cfg.tune.n_jobs``
workers) is timed once, into a temporary folder holding copies of clusters.h5 and
bounds.h5.  Those inputs are made afresh from the config (sample, cluster, bound;
untimed) in a temporary folder unless ``--artifacts`` names a folder to read them from;
``artifacts/<config>/`` is never written.

J, mu and feasibility (violation == 0, i.e. mu <= 1/beta_min) are reported on the dense
grid the stage certifies with (``FINAL_GRID``); the values on the search grid are in the
JSON too.

Usage (repository root, virtualenv active)::

    python benchmarks/tune_baseline.py [--n-clusters 30] [--skip-stage]

Writes ``benchmarks/results/tune_baseline.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stages import (  # noqa: E402
    LOAD_DEADLINE, RESULTS, ROOT, busy_cores, code_fingerprint, cpu_jiffies, machine_info, machine_md, now_utc,
    wait_until_quiet,
)


# --------------------------------------------------------------------------------------
# the problem, as the tune stage builds it
# --------------------------------------------------------------------------------------


def make_inputs(cfg, cfg_path: Path, folder: Path, targets=("cluster", "bound"), log=print) -> list[str]:
    """Run the stages ``targets`` need (and themselves) into ``folder``; untimed."""
    import aerogs_cli.stages  # noqa: F401 - registers the stages
    from aerogs_cli.artifacts import STAGES
    from aerogs_cli.core.errors import CheckFailed
    from aerogs_cli.pipeline import REGISTRY, run_stage

    need: set[str] = set()

    def add(stage):
        if stage not in need:
            need.add(stage)
            for up in REGISTRY[stage].inputs_for(cfg):
                add(up)

    for t in targets:
        add(t)
    order = [s for s in STAGES if s in need]
    for stage in order:
        log(f"making input: {stage}")
        try:
            run_stage(stage, cfg, folder, config_hint=str(cfg_path))
        except CheckFailed as exc:  # the artifact is written; fine as an input
            log(f"  {stage}: {exc}")
    return order


def load_problem(cfg, artifacts_dir: Path):
    from aerogs_cli.artifacts import FILENAMES, read_artifact
    from aerogs_cli.design.tuning import effort_weight, nominal_inertia
    from aerogs_cli.design.tuning import make_problem

    c = read_artifact(artifacts_dir / FILENAMES["cluster"], "cluster")
    b = read_artifact(artifacts_dir / FILENAMES["bound"], "bound")
    formulation = str(b.attrs["formulation"])
    M_hat = nominal_inertia(c["M_hat"], b["nominal_scale"])
    return make_problem(cfg.tune, b["gamma_m"], b["gamma_a"], effort_weight(M_hat, formulation)), formulation


# --------------------------------------------------------------------------------------
# the baseline: one pymoo GA per cluster
# --------------------------------------------------------------------------------------


def make_pymoo_problem(tp):
    """One cluster's tuning as a pymoo problem, evaluated a whole population at a time."""
    from pymoo.core.problem import Problem

    class ClusterProblem(Problem):
        def __init__(self, tp):
            super().__init__(n_var=tp.n_var, n_obj=1, xl=tp.xl, xu=tp.xu)  # elementwise=False
            self.tp = tp

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"] = self.tp.evaluate(np.asarray(x)[None]).J[0]

    return ClusterProblem(tp)


def run_baseline(problem, idx: np.ndarray, cfg) -> dict:
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.callback import Callback
    from pymoo.optimize import minimize

    class BestJ(Callback):  # best J after each generation (cheap; for the convergence table)
        def __init__(self):
            super().__init__()
            self.best = []

        def notify(self, algorithm):
            self.best.append(float(algorithm.opt.get("F").min()))

    X, pops, hist, n_eval, per_cluster_s = [], [], [], [], []
    for k in idx:
        t0 = time.perf_counter()
        tp = problem.subset(np.array([k]))
        cb = BestJ()
        res = minimize(
            make_pymoo_problem(tp),
            GA(pop_size=cfg.tune.population),
            ("n_gen", cfg.tune.generations + 1),
            seed=int(cfg.tune.seed + k),
            callback=cb,
            verbose=False,
        )
        per_cluster_s.append(time.perf_counter() - t0)
        X.append(np.asarray(res.X, float).reshape(-1))
        pops.append(np.asarray(res.pop.get("X"), float))
        hist.append(cb.best)
        n_eval.append(int(res.algorithm.evaluator.n_eval))
    return {
        "X": np.asarray(X),
        "populations": pops,
        "history": np.asarray(hist).T,  # (n_gen + 1, k), row 0 = initial population
        "n_evaluations": n_eval,
        "per_cluster_s": per_cluster_s,
    }


def _final_choice():
    try:
        from aerogs_cli.design.tuning import final_choice
    except ImportError:  # older library: the stage reports GAResult.X
        return None
    return final_choice


def run_batched(problem, idx: np.ndarray, cfg) -> dict:
    from aerogs_cli.design.tuning import BatchGA, MaxGenerations

    final_choice = _final_choice()

    t = cfg.tune
    algo = BatchGA(t.population, t.elite, t.crossover_prob, t.mutation_prob, t.mutation_sigma)
    sub = problem.subset(idx)
    res = algo.run(sub, t.seed + idx, MaxGenerations(t.generations))
    X, how = res.X, "GAResult.X (best on the search grid)"
    pop = getattr(res, "population", None)
    if pop is not None and final_choice is not None:  # what the tune stage does with the last population
        X, how = final_choice(sub, pop)[0], "final_choice(last population) on the dense grid, as the tune stage"
    return {"X": X, "X_search_best": res.X, "choice": how, "history": res.history,
            "n_evaluations": [int(res.n_evaluations)] * len(idx)}  # fmt: skip


def run_stage_once(cfg, cfg_path: Path, artifacts_dir: Path) -> dict:
    """The whole tune stage, into a temporary folder with copies of its inputs."""
    import h5py

    import aerogs_cli.stages  # noqa: F401
    from aerogs_cli.artifacts import FILENAMES
    from aerogs_cli.core.errors import CheckFailed
    from aerogs_cli.pipeline import run_stage

    tmp = Path(tempfile.mkdtemp(prefix="aerogs-bench-tune-"))
    try:
        for name in ("cluster", "bound"):
            shutil.copy2(artifacts_dir / FILENAMES[name], tmp / FILENAMES[name])
        check = None
        t0 = time.perf_counter()
        try:
            res = run_stage("tune", cfg, tmp, config_hint=str(cfg_path))
        except CheckFailed as exc:
            res = exc.result
            check = str(exc)
        wall = time.perf_counter() - t0
        with h5py.File(res.path, "r") as f:
            data = {k: f[k][()] for k in ("Kp", "Kd", "J", "mu", "rmse", "effort", "beta")}
            n_certified = int(f.attrs["n_certified"])
        return {"wall_s": wall, "elapsed_s": res.elapsed_s, "check_failed": check, "data": data,
                "n_certified": n_certified}  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------------------
# metrics
# --------------------------------------------------------------------------------------


def summary(J, mu, violation) -> dict:
    J, mu, violation = (np.asarray(a, float) for a in (J, mu, violation))
    return {
        "n": int(len(J)),
        "J_median": float(np.median(J)),
        "J_max": float(np.max(J)),
        "J_min": float(np.min(J)),
        "J_mean": float(np.mean(J)),
        "feasible_fraction": float(np.mean(violation == 0.0)),
        "mu_median": float(np.median(mu)),
        "mu_max": float(np.max(mu)),
    }


def evaluate_both_grids(problem, idx, X) -> dict:
    from aerogs_cli.design.tuning import final_evaluation

    sub = problem.subset(idx)
    search = sub.evaluate(X[:, None]).take(np.zeros(len(idx), dtype=int))
    dense = final_evaluation(sub, X)
    return {
        "search_grid": summary(search.J, search.mu, search.violation),
        "dense_grid": summary(dense.J, dense.mu, dense.violation),
        "J_dense": dense.J,
    }


def seed_reference(problem, idx) -> dict:
    """J of the best of the GA's four structured initial candidates (no search at all)."""
    from aerogs_cli.design.tuning import final_evaluation
    from aerogs_cli.design.tuning.ga import SEED_WN

    S = np.array([np.r_[[np.log(w * w)] * 6, [np.log(2 * w)] * 6] for w in SEED_WN])
    S = np.clip(S, problem.xl, problem.xu)
    sub = problem.subset(idx)
    ev = sub.evaluate(np.broadcast_to(S, (len(idx),) + S.shape).copy())
    best = np.argmin(ev.J, axis=1)
    X = S[best]
    dense = final_evaluation(sub, X)
    return {"dense_grid": summary(dense.J, dense.mu, dense.violation)}


def convergence(history: np.ndarray, gens=(0, 5, 10, 20, 30, 40)) -> dict:
    """Median over clusters of the best J (search grid) after some generations."""
    return {str(g): float(np.median(history[g])) for g in gens if g < len(history)}


# --------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------


def to_markdown(r: dict) -> str:
    K, n = r["n_clusters_total"], r["n_clusters_subset"]
    b, g, s = r["baseline"], r["batched"], r.get("stage")
    f = lambda x, d=3: f"{x:.{d}g}"  # noqa: E731
    row = lambda name, t_sub, t_all, m: (  # noqa: E731
        f"| {name} | {t_sub} | {t_all} | {f(m['J_median'])} | {f(m['J_max'])} | "
        f"{m['feasible_fraction'] * 100:.0f}% | {f(m['mu_median'])} |"
    )
    L = [
        "# Tuner benchmark: batched GA vs one pymoo GA per cluster",
        "",
        f"Run {r['created_utc']}, config `{r['config']}` (population {r['population']}, "
        f"{r['generations']} generations), {K} clusters (inputs: {r['artifacts']}). {machine_md(r['machine'])}",
        "",
        f"Subset: {n} clusters evenly spaced among the {K} (indices {r['subset_indices'][0]}, "
        f"{r['subset_indices'][1]}, ..., {r['subset_indices'][-1]}); both subset runs in one process, "
        f"{r['threads']} BLAS thread(s).",
        "",
        f"| tuner | wall s, {n} clusters | wall s, {K} clusters | median J | max J | feasible | median mu |",
        "|---|---:|---:|---:|---:|---:|---:|",
        row("pymoo GA per cluster (baseline)", f"{b['wall_s']:.2f}", f"{b['wall_s_all_extrapolated']:.1f} (extrapolated)", b["dense_grid"]),
    ]  # fmt: skip
    if b.get("with_final_choice"):
        L.append(row("baseline + the stage's final dense-grid choice from its last population", "(same run)", "-",
                     b["with_final_choice"]["dense_grid"]))  # fmt: skip
    L += [
        row("BatchGA, same subset", f"{g['wall_s']:.2f}", f"{g['wall_s_all_extrapolated']:.1f} (extrapolated)", g["dense_grid"]),
    ]  # fmt: skip
    if s:
        L.append(row(f"`tune` stage, all {K} clusters ({s['n_jobs']} workers)", "-",
                     f"{s['wall_s']:.1f} (measured)", s["subset_dense_grid"]))  # fmt: skip
    L += [
        "",
        f"J, mu and feasibility (violation = max(0, mu - 1/beta_min) == 0) on the stage's dense grid, over the {n} subset clusters"
        + (" (the stage row: the same clusters taken from its gains.h5)." if s else "."),
        "",
        "| extra | value |",
        "|---|---|",
        f"| speed-up of BatchGA over the baseline, same subset, same process | {b['wall_s'] / g['wall_s']:.1f}x |",
        f"| CPU s of the subset runs (this process), baseline / BatchGA | {b['cpu_s']:.2f} / {g['cpu_s']:.2f} |",
        f"| machine busy cores during baseline / BatchGA{' / stage' if s else ''} (all processes, ours included) | "
        f"{b['machine_busy_cores']:.2f} / {g['machine_busy_cores']:.2f}{' / %.2f' % s['machine_busy_cores'] if s else ''} |",
        f"| evaluations per cluster, baseline / BatchGA | {b['n_evaluations_median']} / {g['n_evaluations_median']} |",
        f"| baseline time per cluster, median / max | {np.median(b['per_cluster_s']):.3f} / {np.max(b['per_cluster_s']):.3f} s |",
        f"| clusters where BatchGA reached a lower J than the baseline | {r['batched_better']} of {n} |",
        f"| median J ratio BatchGA / baseline (per cluster) | {f(r['J_ratio_median'])} |",
        f"| best structured seed only (no search): median / max J, feasible | {f(r['seed_reference']['dense_grid']['J_median'])} / {f(r['seed_reference']['dense_grid']['J_max'])}, {r['seed_reference']['dense_grid']['feasible_fraction'] * 100:.0f}% |",
    ]  # fmt: skip
    if s:
        a = s["all_dense_grid"]
        L += [
            f"| `tune` stage: wall / elapsed_s (build only) | {s['wall_s']:.1f} / {s['elapsed_s']:.1f} s |",
            f"| `tune` stage, all {K}: median / max J, feasible, median mu | {f(a['J_median'])} / {f(a['J_max'])}, {a['feasible_fraction'] * 100:.0f}%, {f(a['mu_median'])} |",
            f"| `tune` stage gains for the subset identical to the subset BatchGA run | {s['subset_identical']} (max abs diff of ln gains {s['subset_max_abs_diff']:.2g}) |",
            f"| `tune` stage check | {s['check_failed'] or 'passed'} |",
        ]  # fmt: skip
    L += ["", "Median best J (search grid) after g generations:", "",
          "| g | " + " | ".join(r["baseline"]["convergence"]) + " |",
          "|---|" + "---:|" * len(r["baseline"]["convergence"]),
          "| baseline | " + " | ".join(f(v) for v in r["baseline"]["convergence"].values()) + " |",
          "| BatchGA | " + " | ".join(f(v) for v in r["batched"]["convergence"].values()) + " |"]  # fmt: skip
    L += [
        "",
        "Notes: the baseline is the vectorised-per-population pymoo version (one `evaluate` call per "
        "cluster and generation), not the elementwise one; it uses pymoo's default GA operators and a "
        "purely random initial population, whereas BatchGA also seeds four critically damped designs "
        "(wn = 5, 10, 20, 40 rad/s). The baseline's and the subset BatchGA's times for all clusters are "
        f"extrapolations (x {K}/{n}); the stage row is measured. Gains chosen: baseline = {b['choice']}; "
        f"BatchGA = {g['choice']}. The search-grid values (in the JSON) include the search margin.",
    ]
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "paper.toml")
    ap.add_argument("--artifacts", type=Path, default=None,
                    help="folder with clusters.h5, bounds.h5 to use (read only); default: make them afresh "
                         "from --config in a temporary folder (untimed)")
    ap.add_argument("--n-clusters", type=int, default=30)
    ap.add_argument("--threads", type=int, default=1, help="BLAS threads of the subset runs")
    ap.add_argument("--skip-stage", action="store_true", help="do not time the full tune stage")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--name", default="tune_baseline")
    ap.add_argument("--no-wait", action="store_true", help="do not wait for elbow_compare.py to finish")
    ap.add_argument("--max-busy", type=float, default=None,
                    help="before each timing also wait until at most this many cores are busy (see --max-wait)")
    ap.add_argument("--max-wait", type=float, default=900.0,
                    help="stop waiting for --max-busy this many s after the start (default 900)")
    args = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))  # so the temporary folder is removed
    LOAD_DEADLINE[0] = time.monotonic() + args.max_wait

    from threadpoolctl import threadpool_limits

    from aerogs_cli.core.config import load_config

    cfg = load_config(args.config)
    made = []
    if args.artifacts is None:
        artifacts = Path(tempfile.mkdtemp(prefix="aerogs-bench-inputs-"))
        atexit.register(shutil.rmtree, artifacts, ignore_errors=True)
        made = make_inputs(cfg, args.config, artifacts)
    else:
        artifacts = args.artifacts
    problem, formulation = load_problem(cfg, artifacts)
    K = problem.n_clusters
    idx = np.unique(np.round(np.linspace(0, K - 1, min(args.n_clusters, K))).astype(int))
    n = len(idx)

    waited = {}
    loads = {}

    def timed(name, fn):
        """Wait for quiet, then run fn() and record wall, CPU (this process) and machine load."""
        waited[name] = 0.0 if args.no_wait else wait_until_quiet(max_busy=args.max_busy)
        loads[f"before_{name}"] = os.getloadavg()[0]
        j0, t0, c0 = cpu_jiffies(), time.perf_counter(), time.process_time()
        out = fn()
        out["wall_s"], out["cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
        out["machine_busy_cores"] = busy_cores(j0)
        print(f"  {out['wall_s']:.2f} s (machine busy cores {out['machine_busy_cores']:.2f})", flush=True)
        return out

    with threadpool_limits(args.threads):
        problem.subset(idx[:2]).evaluate(np.zeros((2, 4, 12)) + problem.xl)  # warm-up (imports, caches)

        print(f"BatchGA on {n} clusters ...", flush=True)
        batched = timed("batched", lambda: run_batched(problem, idx, cfg))

        print(f"pymoo GA per cluster on {n} clusters ...", flush=True)
        base = timed("baseline", lambda: run_baseline(problem, idx, cfg))

        ev_b = evaluate_both_grids(problem, idx, base["X"])
        fc = _final_choice()
        ev_b_fc = None
        if fc is not None:
            sub = problem.subset(idx)
            Xfc = np.stack([fc(sub.subset(np.array([i])), P[None])[0][0] for i, P in enumerate(base["populations"])])
            ev_b_fc = evaluate_both_grids(problem, idx, Xfc)
        ev_g = evaluate_both_grids(problem, idx, batched["X"])
        seed_ref = seed_reference(problem, idx)

    result = {
        "benchmark": "tune_baseline",
        "created_utc": now_utc(),
        "config": os.path.relpath(args.config.resolve(), ROOT),
        "artifacts": (f"made afresh ({', '.join(made)}) in a temporary folder" if made
                      else os.path.relpath(artifacts.resolve(), ROOT)),
        "formulation": formulation,
        "machine": machine_info(),
        "code": code_fingerprint(),
        "waited_s": waited,
        "max_busy": args.max_busy,
        "max_wait": args.max_wait,
        "threads": args.threads,
        "population": cfg.tune.population,
        "generations": cfg.tune.generations,
        "n_clusters_total": K,
        "n_clusters_subset": n,
        "subset_indices": idx.tolist(),
        "baseline": {
            "description": "pymoo GA (default operators), one minimize() per cluster, vectorised _evaluate "
                           "(one TuningProblem.evaluate call per generation), sequential",
            "wall_s": base["wall_s"],
            "cpu_s": base["cpu_s"],
            "machine_busy_cores": base["machine_busy_cores"],
            "wall_s_all_extrapolated": base["wall_s"] * K / n,
            "per_cluster_s": base["per_cluster_s"],
            "n_evaluations_median": int(np.median(base["n_evaluations"])),
            "search_grid": ev_b["search_grid"],
            "dense_grid": ev_b["dense_grid"],
            "convergence": convergence(base["history"]),
            "J_dense_per_cluster": ev_b["J_dense"].tolist(),
            "choice": "res.X of pymoo (best on the search grid, with the search margin)",
            "with_final_choice": None if ev_b_fc is None else {
                "description": "the best of pymoo's last population by J on the dense grid (as the tune stage chooses)",
                "dense_grid": ev_b_fc["dense_grid"],
                "J_dense_per_cluster": ev_b_fc["J_dense"].tolist(),
            },
        },
        "batched": {
            "description": "BatchGA.run(problem.subset(idx), seed + idx, MaxGenerations(generations)), one process",
            "wall_s": batched["wall_s"],
            "cpu_s": batched["cpu_s"],
            "machine_busy_cores": batched["machine_busy_cores"],
            "wall_s_all_extrapolated": batched["wall_s"] * K / n,
            "n_evaluations_median": int(np.median(batched["n_evaluations"])),
            "search_grid": ev_g["search_grid"],
            "dense_grid": ev_g["dense_grid"],
            "convergence": convergence(batched["history"]),
            "J_dense_per_cluster": ev_g["J_dense"].tolist(),
            "choice": batched["choice"],
        },
        "batched_better": int(np.sum(ev_g["J_dense"] < ev_b["J_dense"])),
        "J_ratio_median": float(np.median(ev_g["J_dense"] / ev_b["J_dense"])),
        "seed_reference": seed_ref,
    }  # fmt: skip

    if not args.skip_stage:
        print(f"tune stage on all {K} clusters ...", flush=True)
        waited["stage"] = 0.0 if args.no_wait else wait_until_quiet(max_busy=args.max_busy)
        loads["before_stage"] = os.getloadavg()[0]
        j0 = cpu_jiffies()
        st = run_stage_once(cfg, args.config, artifacts)
        st["machine_busy_cores"] = busy_cores(j0)
        print(f"  {st['wall_s']:.2f} s (machine busy cores {st['machine_busy_cores']:.2f})", flush=True)
        d = st["data"]
        viol = np.maximum(0.0, d["mu"] - 1.0 / cfg.tune.beta_min)
        Xs = np.log(np.concatenate([d["Kp"], d["Kd"]], axis=1))
        diff = float(np.max(np.abs(Xs[idx] - batched["X"])))
        result["stage"] = {
            "wall_s": st["wall_s"],
            "machine_busy_cores": st["machine_busy_cores"],
            "elapsed_s": st["elapsed_s"],
            "n_jobs": cfg.tune.n_jobs,
            "chunk": cfg.tune.chunk,
            "check_failed": st["check_failed"],
            "n_certified": st["n_certified"],
            "all_dense_grid": summary(d["J"], d["mu"], viol),
            "subset_dense_grid": summary(d["J"][idx], d["mu"][idx], viol[idx]),
            "subset_identical": bool(diff < 1e-9),
            "subset_max_abs_diff": diff,
        }

    result["loadavg_1min"] = loads
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{args.name}.json").write_text(json.dumps(result, indent=2) + "\n")
    md = to_markdown(result)
    (args.out / f"{args.name}.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
