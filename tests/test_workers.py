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
