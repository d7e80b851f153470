"""Worker processes exit with their parent (issue 11, section 3).

Before: SIGKILL of a ``tune`` with two workers left 2 loky workers and 2 helper
processes running for about six minutes (the idle timeout and more).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .helpers import ENV, copy_folder, variant


def session_members(sid: int) -> list[int]:
    """Pids of the live (not zombie) processes of session ``sid``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        state, session = fields[0], int(fields[3])
        if session == sid and state != "Z":
            out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_sigkilled_tune_leaves_no_worker_running(pipeline, tmp_path):
    cfg = variant(tmp_path / "two-workers.toml", {"tune.chunk": 6, "tune.n_jobs": 2, "tune.population": 24,
                                                  "tune.generations": 1000})  # fmt: skip
    folder = copy_folder(pipeline, tmp_path / "arts")
    (folder / "gains.h5").unlink()
    cmd = [sys.executable, "-m", "aerogs_cli", "tune", "-c", str(cfg), "--artifacts", str(folder)]
    with open(tmp_path / "tune.out", "w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ, **ENV),
                                cwd=tmp_path, start_new_session=True)  # fmt: skip
    sid = proc.pid
    try:
        deadline = time.monotonic() + 120
        # wait until the workers run (more processes than the parent in its session)
        while len(session_members(sid)) < 3:
            assert proc.poll() is None, (tmp_path / "tune.out").read_text()
            assert time.monotonic() < deadline, "the workers never started"
            time.sleep(0.05)
        workers = [p for p in session_members(sid) if p != proc.pid]
        assert len(workers) >= 2, workers
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 10
        while session_members(sid) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = session_members(sid)
        assert left == [], f"still running after 10 s: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in session_members(sid):
            os.kill(pid, signal.SIGKILL)


def loky_workers(sid: int) -> list[int]:
    """The loky worker processes of session ``sid``."""
    out = []
    for pid in session_members(sid):
        try:
            if b"popen_loky_posix" in Path(f"/proc/{pid}/cmdline").read_bytes():
                out.append(pid)
        except OSError:
            pass
    return out


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process, s (0 when it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def path_without(tmp_path: Path, program: str) -> str:
    """A PATH of one folder linking every program of this PATH but ``program``."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for d in os.environ.get("PATH", "").split(os.pathsep):
        if not os.path.isdir(d):
            continue
        for name in os.listdir(d):
            link = bin_dir / name
            if name != program and not link.exists():
                link.symlink_to(Path(d) / name)
    return str(bin_dir)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_ctrl_c_without_pgrep_stops_the_workers_and_exits(pipeline, tmp_path):
    """Before: without psutil, loky stopped its workers with ``pgrep -P``; without pgrep
    (no procps) its fallback failed and the process waited forever after Ctrl-C."""
    cfg = variant(tmp_path / "two-workers.toml", {"tune.chunk": 6, "tune.n_jobs": 2, "tune.population": 24,
                                                  "tune.generations": 1000})  # fmt: skip
    folder = copy_folder(pipeline, tmp_path / "arts")
    (folder / "gains.h5").unlink()
    hide = tmp_path / "no-psutil"
    hide.mkdir()
    (hide / "sitecustomize.py").write_text("import sys\nsys.modules['psutil'] = None\n")  # as on a host without it
    env = dict(os.environ, **ENV, PATH=path_without(tmp_path, "pgrep"), PYTHONPATH=str(hide))
    cmd = [sys.executable, "-m", "aerogs_cli", "tune", "-c", str(cfg), "--artifacts", str(folder)]
    with open(tmp_path / "tune.out", "w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=tmp_path, start_new_session=True)
    sid = proc.pid
    try:
        deadline = time.monotonic() + 120
        # the workers at work, past their imports (a worker interrupted while importing
        # exits by itself, and nothing needs stopping): 3 s of CPU each
        while len(workers := loky_workers(sid)) < 2 or min(cpu_seconds(p) for p in workers) < 3.0:
            assert proc.poll() is None, (tmp_path / "tune.out").read_text()
            assert time.monotonic() < deadline, "the workers never started"
            time.sleep(0.1)
        os.killpg(sid, signal.SIGINT)  # Ctrl-C: the whole foreground group
        try:
            code = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail(f"still running 60 s after Ctrl-C: {session_members(sid)}")
        text = (tmp_path / "tune.out").read_text()
        assert code == 130, text
        assert text.splitlines()[-1] == "interrupted", text
        deadline = time.monotonic() + 10
        while session_members(sid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert session_members(sid) == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in session_members(sid):
            os.kill(pid, signal.SIGKILL)


def test_children_of_reads_the_process_tree(tmp_path):
    from aerogs_cli.execution.workers import children_of, kill_process_tree

    parent = subprocess.Popen([sys.executable, "-c", "import subprocess, sys, time; "
                               "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); time.sleep(60)"])  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while not children_of(parent.pid):
            assert time.monotonic() < deadline
            time.sleep(0.02)
        (child,) = children_of(parent.pid)
        assert parent.pid in children_of(os.getpid())
        kill_process_tree(parent.pid)
        assert parent.wait(timeout=10) == -signal.SIGKILL
        deadline = time.monotonic() + 10
        while Path(f"/proc/{child}").exists() and "Z" not in Path(f"/proc/{child}/stat").read_text().split(")")[-1][:3]:
            assert time.monotonic() < deadline, "the grandchild survived"
            time.sleep(0.02)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
