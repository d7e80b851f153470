"""Scale run of the executor seam: tune (K = 1,000) and validate (Monte Carlo flights of
30 s) on the local backend and on a Dask LocalCluster, with 1 and 2 workers.

The campaign is ``benchmarks/scale.toml`` (paper design, ``cluster.k = 1000``, 1,000
Monte Carlo flights).  ``sample``, ``cluster`` and ``bound`` are made once (local,
untimed) into ``--artifacts`` (default ``artifacts/scale/``); then for each of

    local, 1 worker     LocalExecutor(n_jobs=1, threads=1)
    local, 2 workers    LocalExecutor(n_jobs=2, threads=1)
    dask, 1 worker      a LocalCluster of 1 single-threaded worker process on 127.0.0.1
    dask, 2 workers     a LocalCluster of 2

the ``tune`` stage (checkpoints cleared first) and the ``validate`` stage run with
:func:`aerogs_cli.pipeline.run_stage`, and the script records the wall time of each stage,
each parallel map's compute time, the shared data sent (bytes, seconds) against it, and
the artifacts' ``content_sha256`` (which must agree across all four runs).  Every worker
uses one BLAS thread, so "1 worker" is one core.

Usage (repository root, virtualenv with ``.[dask]`` or ``.[test]``)::

    python benchmarks/scale.py                         # 1,000 flights (about 2 h on 2 cores)
    python benchmarks/scale.py --flights 100           # reduced Monte Carlo
    python benchmarks/scale.py --runs dask-2,local-2   # a subset of the four runs

Writes ``benchmarks/results/scale.json`` and ``benchmarks/results/scale.md`` (``--name``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stages import RESULTS, ROOT, busy_cores, code_fingerprint, cpu_jiffies, machine_info, machine_md, now_utc  # noqa: E402

RUNS = {"local-1": ("local", 1), "local-2": ("local", 2), "dask-1": ("dask", 1), "dask-2": ("dask", 2)}


def tree_cpu_s() -> dict[int, float]:
    """CPU seconds (user + system) of this process and each of its live descendants (the
    local backend's loky workers, the LocalCluster's nannies and workers) by pid, via psutil."""
    import psutil

    me = psutil.Process()
    out = {}
    for p in [me, *me.children(recursive=True)]:
        try:
            t = p.cpu_times()
            out[p.pid] = t.user + t.system
        except psutil.Error:  # exited in between
            pass
    return out


def cpu_since(start: dict[int, float]) -> float:
    """CPU seconds spent since ``start`` (a :func:`tree_cpu_s`) by the processes alive now:
    a process that exited in between is not counted (so this is a lower bound), one that
    started in between counts in full."""
    return sum(v - start.get(pid, 0.0) for pid, v in tree_cpu_s().items())


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def executor(kind: str, n: int):
    from aerogs_cli.execution import LocalExecutor
    from aerogs_cli.execution.dask_backend import DaskExecutor

    if kind == "local":
        return LocalExecutor(n_jobs=n, threads=1)
    return DaskExecutor.local_cluster(n, threads=1)


def prepare(cfg, folder: Path) -> dict:
    from aerogs_cli.pipeline import run_stage, status

    state = {r.stage: r.state for r in status(cfg, folder)}
    made = {}
    for stage in ("sample", "cluster", "bound"):
        if state[stage] != "fresh":
            t0 = time.perf_counter()
            run_stage(stage, cfg, folder)
            made[stage] = time.perf_counter() - t0
            log(f"prepared {stage} in {made[stage]:.1f} s")
            state = {r.stage: r.state for r in status(cfg, folder)}
    return made


def one_run(name: str, cfg, folder: Path) -> dict:
    from aerogs_cli.artifacts import FILENAMES, read_artifact
    from aerogs_cli.core.errors import CheckFailed
    from aerogs_cli.pipeline import run_stage

    kind, n = RUNS[name]
    t0 = time.perf_counter()
    ex = executor(kind, n)
    out = {"backend": kind, "workers": n, "startup_s": time.perf_counter() - t0, "stages": {}, "maps": []}
    log(f"{name}: {ex.describe()} up in {out['startup_s']:.2f} s")
    try:
        for stage in ("tune", "validate"):
            shutil.rmtree(folder / ".checkpoints", ignore_errors=True)
            (folder / FILENAMES[stage]).unlink(missing_ok=True)
            j0, t1, c0 = cpu_jiffies(), time.perf_counter(), tree_cpu_s()
            failed = None
            try:
                run_stage(stage, cfg, folder, executor=ex)
            except CheckFailed as exc:  # the artifact is written; record the check
                failed = str(exc)
            wall = time.perf_counter() - t1
            cpu = cpu_since(c0)  # processes alive at the end only: a worker that exited is not counted
            art = read_artifact(folder / FILENAMES[stage], stage)
            out["stages"][stage] = {"wall_s": wall, "cpu_s": cpu, "busy_cores": busy_cores(j0),
                                    "content_sha256": art.content_sha256, "check_failed": failed}  # fmt: skip
            log(f"{name}: {stage} {wall:.1f} s, {cpu:.1f} CPU s (machine busy {out['stages'][stage]['busy_cores']:.2f} cores)"
                + (f" [check failed: {failed[:80]}]" if failed else ""))  # fmt: skip
        out["maps"] = [dict(task=s.task, n_items=s.n_items, workers=s.workers, shared_bytes=s.shared_bytes,
                            transfer_s=s.transfer_s, compute_s=s.compute_s, retried=s.retried) for s in ex.stats]  # fmt: skip
    finally:
        ex.close()
    return out


def per_unit(run: dict, K: int, flights: int) -> dict:
    maps = {m["task"]: m for m in run["maps"]}
    return {
        "tune_s_per_cluster": maps["tune"]["compute_s"] / K,
        "dense_s_per_cluster": maps["validate: dense beta"]["compute_s"] / K,
        "mc_s_per_flight": maps["validate: Monte Carlo"]["compute_s"] / flights if flights else float("nan"),
    }


def markdown(res: dict) -> str:
    K, F, dur = res["clusters"], res["flights"], res["duration_s"]
    L = ["# Scale run: tune and validate on the local backend and on Dask", ""]
    L.append(f"Campaign `benchmarks/scale.toml`: K = {K:,} clusters, {F:,} Monte Carlo flights of {dur:g} s"
             + (f" (reduced from {res['campaign_flights']:,}: see below)" if F != res["campaign_flights"] else "") + ".")
    L.append(machine_md(res["machine"]) + f" Started {res['started_utc']}, finished {res['finished_utc']}.")
    L.append("Every worker has one BLAS thread; the machine is shared with other jobs, so 'busy cores' (all "
             "processes, ours included) shows how disturbed each timing was.")
    L += ["", "| run | tune [s] | validate [s] | MC map [s] | s / flight | dense-beta map [s] | tune s / cluster | "
          "startup [s] | our CPU s (tune / validate) | busy cores (tune / validate) |",
          "|---|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for name, r in res["runs"].items():
        u = per_unit(r, K, F)
        maps = {m["task"]: m for m in r["maps"]}
        st = r["stages"]
        cpu = " / ".join(f"{st[x]['cpu_s']:.0f}" if "cpu_s" in st[x] else "-" for x in ("tune", "validate"))
        L.append(f"| {name} | {st['tune']['wall_s']:.1f} | {st['validate']['wall_s']:.1f} | "
                 f"{maps['validate: Monte Carlo']['compute_s']:.1f} | {u['mc_s_per_flight']:.3f} | "
                 f"{maps['validate: dense beta']['compute_s']:.1f} | {u['tune_s_per_cluster']:.4f} | "
                 f"{r['startup_s']:.2f} | {cpu} | {st['tune']['busy_cores']:.2f} / {st['validate']['busy_cores']:.2f} |")
    L += ["", "Speed-up, 2 workers over 1 (stage wall time):", "",
          "| backend | tune | validate | Monte Carlo map |", "|---|---:|---:|---:|"]
    for kind in ("local", "dask"):
        a, b = res["runs"].get(f"{kind}-1"), res["runs"].get(f"{kind}-2")
        if a and b:
            ma, mb = ({m["task"]: m for m in x["maps"]} for x in (a, b))
            L.append(f"| {kind} | {a['stages']['tune']['wall_s'] / b['stages']['tune']['wall_s']:.2f} | "
                     f"{a['stages']['validate']['wall_s'] / b['stages']['validate']['wall_s']:.2f} | "
                     f"{ma['validate: Monte Carlo']['compute_s'] / mb['validate: Monte Carlo']['compute_s']:.2f} |")
    L += ["", "Data moved once per map (Dask: shared data scattered to every worker) against compute:", "",
          "| run | map | items | shared data [MB] | x workers | transfer [s] | compute [s] | transfer / compute |",
          "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name, r in res["runs"].items():
        if r["backend"] != "dask":
            continue
        for m in r["maps"]:
            L.append(f"| {name} | {m['task']} | {m['n_items']} | {m['shared_bytes'] / 1e6:.3f} | {m['workers']} | "
                     f"{m['transfer_s']:.3f} | {m['compute_s']:.1f} | {m['transfer_s'] / max(m['compute_s'], 1e-9):.2%} |")
    hashes = {(st, r["stages"][st]["content_sha256"]) for r in res["runs"].values() for st in ("tune", "validate")}
    L += ["", f"content_sha256 identical across the runs: **{'yes' if len(hashes) == 2 else 'NO'}** "
          f"(gains.h5 {res['hashes'].get('tune', '?')[:16]}..., validation.h5 {res['hashes'].get('validate', '?')[:16]}...)."]
    return "\n".join(L) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "benchmarks" / "scale.toml")
    ap.add_argument("--artifacts", type=Path, default=ROOT / "artifacts" / "scale")
    ap.add_argument("--flights", type=int, default=None, help="Monte Carlo flights (default: the config's)")
    ap.add_argument("--runs", default=",".join(RUNS), help=f"comma-separated subset of {', '.join(RUNS)}")
    ap.add_argument("--name", default="scale")
    args = ap.parse_args()

    import aerogs_cli.stages  # noqa: F401 - registers the stages
    from aerogs_cli.core.config import load_config

    base = load_config(args.config)
    cfg = base
    if args.flights is not None:
        cfg = base.model_copy(update={"validation": base.validation.model_copy(update={"mc_scenarios": args.flights})})
    args.artifacts.mkdir(parents=True, exist_ok=True)
    res = {
        "started_utc": now_utc(), "machine": machine_info(), "code": code_fingerprint(),
        "config": str(args.config.relative_to(ROOT)) if args.config.is_relative_to(ROOT) else str(args.config),
        "clusters": cfg.cluster.k, "flights": cfg.validation.mc_scenarios, "campaign_flights": base.validation.mc_scenarios,
        "duration_s": cfg.validation.mc_duration, "runs": {},
    }  # fmt: skip
    res["prepare_s"] = prepare(cfg, args.artifacts)
    out_json = RESULTS / f"{args.name}.json"
    for name in args.runs.split(","):
        res["runs"][name] = one_run(name, cfg, args.artifacts)
        out_json.write_text(json.dumps(res, indent=2))  # partial results survive an interruption
    res["finished_utc"] = now_utc()
    res["hashes"] = {st: next(iter(res["runs"].values()))["stages"][st]["content_sha256"] for st in ("tune", "validate")}
    out_json.write_text(json.dumps(res, indent=2))
    (RESULTS / f"{args.name}.md").write_text(markdown(res))
    log(f"wrote {out_json} and {args.name}.md")


if __name__ == "__main__":
    main()
