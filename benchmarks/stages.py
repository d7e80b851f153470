"""Time every pipeline stage at paper scale.

Runs ``sample, elbow, cluster, bound, tune`` (and ``validate``, ``simulate`` when they
are registered in :data:`aerogs_cli.pipeline.REGISTRY`) with :func:`run_stage` into a
fresh temporary artifacts folder, so ``artifacts/<config>/`` is never touched.  For each
stage it records the StageResult's ``elapsed_s`` (input reading + build) and the wall
time of the whole ``run_stage`` call (adds the HDF5 write, the figures and the lock).
A stage raising :class:`aerogs_cli.core.errors.CheckFailed` still counts: its artifact was
written and its time is recorded, with the failed check.

When ``--stages`` selects stages whose inputs are not made in the same run, the inputs
are copied from ``--inputs`` (default ``artifacts/<config stem>/``) into the temporary
folder first.

Usage (from the repository root, virtualenv active)::

    python benchmarks/stages.py                       # all stages, configs/paper.toml
    python benchmarks/stages.py --stages tune         # one stage (inputs copied)
    python benchmarks/stages.py --config configs/x.toml --name stages_x

Writes ``benchmarks/results/<name>.json`` and ``benchmarks/results/<name>.md``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"

#: Wall-time targets, s (stages not listed have none).
TARGETS = {"sample": 5.0, "elbow": 30.0, "tune": 60.0, "simulate": 10.0}

#: A benchmark that must not overlap our timings (another helper may run it).
BUSY_SCRIPTS = ("elbow_compare.py",)


# --------------------------------------------------------------------------------------
# shared helpers (also imported by tune_baseline.py)
# --------------------------------------------------------------------------------------


def _ancestors() -> set[int]:
    pids, pid = set(), os.getpid()
    while pid > 1:
        pids.add(pid)
        try:
            with open(f"/proc/{pid}/stat") as f:
                pid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    return pids


def busy_processes(names=BUSY_SCRIPTS) -> list[str]:
    """Running processes whose argv has an element ending in one of ``names``."""
    mine = _ancestors()
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) in mine:
            continue
        try:
            argv = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        args = [a.decode(errors="replace") for a in argv if a]
        if any(os.path.basename(a) in names for a in args):
            found.append(f"{d.name}: {' '.join(args)[:120]}")
    return found


def cpu_jiffies() -> tuple[int, int]:
    """(busy, total) jiffies of the whole machine, from /proc/stat."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    idle = v[3] + (v[4] if len(v) > 4 else 0)  # idle + iowait
    total = sum(v[:8])  # guest time is already in user
    return total - idle, total


def busy_cores(since: tuple[int, int], until: tuple[int, int] | None = None) -> float:
    """Average number of busy cores (all processes) between two :func:`cpu_jiffies`."""
    until = until or cpu_jiffies()
    db, dt = until[0] - since[0], until[1] - since[1]
    return db / dt * (os.cpu_count() or 1) if dt > 0 else float("nan")


#: monotonic time after which :func:`wait_until_quiet` no longer waits for the load
#: (set from ``--max-wait`` at start; it always waits for :data:`BUSY_SCRIPTS`).
LOAD_DEADLINE = [float("inf")]


def wait_until_quiet(poll_s: float = 30.0, max_busy: float | None = None, log=print) -> float:
    """Block while a process of :data:`BUSY_SCRIPTS` runs, and (``max_busy``) while the
    machine has more than ``max_busy`` busy cores over a 5 s sample, until
    :data:`LOAD_DEADLINE`.  Returns the seconds waited."""
    t0 = time.monotonic()
    while True:
        busy = busy_processes()
        if busy:
            log(f"waiting for {busy[0]} (poll every {poll_s:g} s)")
            time.sleep(poll_s)
            continue
        if max_busy is None:
            return time.monotonic() - t0
        j0 = cpu_jiffies()
        time.sleep(5.0)
        load = busy_cores(j0)
        if load <= max_busy:
            return time.monotonic() - t0
        if time.monotonic() > LOAD_DEADLINE[0]:
            log(f"machine still busy ({load:.2f} cores); --max-wait reached, timing anyway")
            return time.monotonic() - t0
        log(f"machine busy ({load:.2f} cores > {max_busy:g}); poll every {poll_s:g} s")
        time.sleep(poll_s)


def machine_info() -> dict:
    """nproc, CPU model, Python and library versions."""
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {
        "nproc": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "cpu_count": os.cpu_count(),
        "cpu_model": model,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "loadavg_at_start": list(os.getloadavg()),
    }
    import numpy

    info["numpy"] = numpy.__version__
    for mod in ("scipy", "sklearn", "pymoo", "h5py", "aerogs_cli"):
        try:
            m = __import__(mod)
            info[mod] = getattr(m, "__version__", "?")
        except Exception:  # noqa: BLE001 - informational only
            info[mod] = None
    try:
        from threadpoolctl import threadpool_info

        info["blas"] = sorted({f"{p.get('internal_api')} ({p.get('num_threads')} threads)" for p in threadpool_info()})
    except Exception:  # noqa: BLE001
        pass
    return info


def machine_md(m: dict) -> str:
    return (
        f"Machine: {m['nproc']} cores ({m['cpu_model']}), Python {m['python']}, numpy {m['numpy']}"
        + (f", pymoo {m['pymoo']}" if m.get("pymoo") else "")
        + f", {m['platform']}; load average {m['loadavg_at_start'][0]:.2f} when started."
    )


def code_fingerprint() -> dict:
    """SHA-256 over the library's sources, and their newest modification time (no git)."""
    import hashlib

    h, newest = hashlib.sha256(), 0.0
    for f in sorted((ROOT / "aerogs_cli").rglob("*.py")):
        h.update(str(f.relative_to(ROOT)).encode() + b"\0" + f.read_bytes())
        newest = max(newest, f.stat().st_mtime)
    when = _dt.datetime.fromtimestamp(newest, _dt.timezone.utc).isoformat(timespec="seconds")
    return {"aerogs_cli_sources_sha256": h.hexdigest()[:16], "newest_source_mtime_utc": when}


def now_utc() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


# --------------------------------------------------------------------------------------
# the benchmark
# --------------------------------------------------------------------------------------


def pipeline_stages() -> list[str]:
    """Registered stages in pipeline order."""
    from aerogs_cli.pipeline import stage_order

    return list(stage_order())


def time_stages(cfg_path: Path, stages: list[str], inputs_dir: Path, keep: bool = False, wait=None,
                log=print) -> dict:  # fmt: skip
    from aerogs_cli.artifacts import FILENAMES
    from aerogs_cli.core.config import load_config
    from aerogs_cli.core.errors import CheckFailed
    from aerogs_cli.pipeline import REGISTRY, run_stage

    cfg = load_config(cfg_path)
    tmp = Path(tempfile.mkdtemp(prefix="aerogs-bench-stages-"))
    log(f"artifacts folder: {tmp}")
    rows = []
    try:
        for stage in stages:
            spec = REGISTRY[stage]
            copied = []
            for name in spec.inputs_for(cfg):
                dst = tmp / FILENAMES[name]
                src = inputs_dir / FILENAMES[name]
                if not dst.exists() and src.exists():
                    shutil.copy2(src, dst)
                    copied.append(FILENAMES[name])
            row = {"stage": stage, "inputs_copied": copied, "check_failed": False, "error": None}
            if wait is not None:
                row["waited_s"] = wait()
            row["loadavg_1min_before"] = os.getloadavg()[0]
            j0 = cpu_jiffies()
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                res = run_stage(stage, cfg, tmp, config_hint=str(cfg_path))
            except CheckFailed as exc:
                res = getattr(exc, "result", None)
                row["check_failed"] = True
                row["message"] = str(exc)
            except Exception as exc:  # noqa: BLE001 - record and go on with the next stage
                res = None
                row["error"] = f"{type(exc).__name__}: {exc}"
            wall = time.perf_counter() - t0
            row["wall_s"] = wall
            row["cpu_s_main_process"] = time.process_time() - c0  # worker processes not included
            row["loadavg_1min_after"] = os.getloadavg()[0]
            row["machine_busy_cores"] = busy_cores(j0)  # all processes, ours included
            row["elapsed_s"] = res.elapsed_s if res is not None else None
            row["write_and_figures_s"] = wall - res.elapsed_s if res is not None else None
            if res is not None and res.path.exists():
                row["artifact_bytes"] = res.path.stat().st_size
            target = TARGETS.get(stage)
            row["target_s"] = target
            row["met"] = None if target is None or row["error"] else bool(wall < target)
            rows.append(row)
            status = row["error"] or ("CheckFailed" if row["check_failed"] else "ok")
            el = f"{row['elapsed_s']:.2f}" if row["elapsed_s"] is not None else "-"
            log(f"{stage:9s} wall {wall:8.2f} s  elapsed_s {el:>8s}  {status}")
    finally:
        if keep:
            log(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return {"artifacts_dir": str(tmp), "kept": keep, "stages": rows}


def to_markdown(res: dict) -> str:
    lines = [
        f"# Stage timings ({res['config']})",
        "",
        f"Run {res['created_utc']}. {machine_md(res['machine'])}",
        f"Stages registered when run: {', '.join(res['registered'])}."
        + (f" Not registered (skipped): {', '.join(res['not_registered'])}." if res["not_registered"] else ""),
        "",
        "| stage | wall s | target | met? |",
        "|---|---:|---:|---|",
    ]
    for r in res["stages"]:
        target = f"< {r['target_s']:g} s" if r["target_s"] is not None else "-"
        met = "-" if r["met"] is None else ("yes" if r["met"] else "**no**")
        if r["error"]:
            met = "error"
        lines.append(f"| {r['stage']} | {r['wall_s']:.2f} | {target} | {met} |")
    lines.append(f"| **total** | {sum(r['wall_s'] for r in res['stages']):.2f} | | |")
    lines += [
        "",
        "Wall = the whole `run_stage` call (read inputs, build, HDF5 write, figures, lock);",
        "`elapsed_s` = the StageResult's time (read inputs + build, no write); busy cores = average number of",
        f"busy cores of the whole machine during the stage (ours included; {res['machine']['nproc']} available).",
        "",
        "| stage | elapsed_s | write + figures s | busy cores (machine) | artifact MB | check | inputs copied |",
        "|---|---:|---:|---:|---:|---|---|",
    ]
    for r in res["stages"]:
        el = f"{r['elapsed_s']:.2f}" if r["elapsed_s"] is not None else "-"
        wf = f"{r['write_and_figures_s']:.2f}" if r["write_and_figures_s"] is not None else "-"
        mb = f"{r['artifact_bytes'] / 1e6:.2f}" if r.get("artifact_bytes") else "-"
        check = r["error"] or ("CheckFailed: " + r["message"][:100] if r["check_failed"] else "passed")
        check = check.replace("|", "\\|")
        bc = f"{r['machine_busy_cores']:.2f}"
        lines.append(f"| {r['stage']} | {el} | {wf} | {bc} | {mb} | {check} | {', '.join(r['inputs_copied']) or '-'} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "paper.toml")
    ap.add_argument("--stages", default="", help="comma-separated subset (default: every registered stage)")
    ap.add_argument("--inputs", type=Path, default=None,
                    help="where to copy inputs not made in this run from (default artifacts/<config stem>)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--name", default="stages", help="result file stem (default: stages)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary artifacts folder")
    ap.add_argument("--no-wait", action="store_true", help="do not wait for elbow_compare.py to finish")
    ap.add_argument("--max-busy", type=float, default=None,
                    help="before each stage also wait until at most this many cores are busy (see --max-wait)")
    ap.add_argument("--max-wait", type=float, default=900.0,
                    help="stop waiting for --max-busy this many s after the start (default 900)")
    args = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))  # so the temporary folder is removed
    LOAD_DEADLINE[0] = time.monotonic() + args.max_wait

    registered = pipeline_stages()
    from aerogs_cli.artifacts import STAGES

    if args.stages:
        wanted = [s.strip() for s in args.stages.split(",") if s.strip()]
        unknown = [s for s in wanted if s not in STAGES]
        if unknown:
            ap.error(f"unknown stages {unknown}; known: {', '.join(STAGES)}")
        skipped = [s for s in wanted if s not in registered]
        stages = [s for s in STAGES if s in wanted and s in registered]
    else:
        skipped = [s for s in STAGES if s not in registered]
        stages = registered
    for s in skipped:
        print(f"{s}: not registered, skipped")
    inputs_dir = args.inputs or ROOT / "artifacts" / args.config.stem

    if args.no_wait:
        wait = None
    else:
        def wait():  # before every stage: elbow_compare.py (always) and the machine's load (--max-busy)
            return wait_until_quiet(max_busy=args.max_busy)
    res = {
        "benchmark": "stages",
        "created_utc": now_utc(),
        "config": os.path.relpath(args.config.resolve(), ROOT),
        "machine": machine_info(),
        "code": code_fingerprint(),
        "registered": registered,
        "not_registered": skipped,
        "max_busy": args.max_busy,
        "max_wait": args.max_wait,
        "targets_s": TARGETS,
        "inputs_dir": str(inputs_dir),
    }
    res.update(time_stages(args.config, stages, inputs_dir, keep=args.keep, wait=wait))
    res["total_wall_s"] = sum(r["wall_s"] for r in res["stages"])
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{args.name}.json").write_text(json.dumps(res, indent=2) + "\n")
    md = to_markdown(res)
    (args.out / f"{args.name}.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
