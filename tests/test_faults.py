"""Faults: a killed ``tune`` resumes from its checkpoints, damaged artifacts are refused
with one line (and nothing else is touched), bad command-line input and bad configs
exit 2 naming the problem.

The quick pipeline folder is shared with ``test_pipeline`` (one ``aerogs run`` per
session); every test here works on a private copy.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from aerogs_cli.artifacts import FILENAMES, REQUIRED_DATASETS, STAGES, read_artifact
from aerogs_cli.core.config import load_config

from .conftest import CERTIFIED
from .helpers import (
    ENV,
    copy_folder,
    datasets_of,
    invoke,
    one_line,
    slow_tune_config,
    snapshot,
    variant,
)


def chunk_files(folder: Path) -> list[Path]:
    return sorted((folder / ".checkpoints").glob("tune-*/chunk-*.npz"))


def tune_cmd(cfg: Path, folder: Path) -> list[str]:
    return [sys.executable, "-m", "aerogs_cli", "tune", "-c", str(cfg), "--artifacts", str(folder)]


def assert_no_partial_gains(folder: Path):
    """After a kill: either no gains.h5 or a complete, readable one."""
    path = folder / "gains.h5"
    if path.exists():
        read_artifact(path, "tune")


def assert_resumed_run(res, n_resumed: int):
    assert res.exit_code == 0, res.output
    row = next((ln for ln in res.stdout.splitlines() if "resumed from checkpoint" in ln), None)
    assert row is not None, res.stdout
    assert f"{n_resumed} chunks" in row, row


# --------------------------------------------------------------------------------------
# SIGKILL and resume
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def slow(pipeline, tmp_path_factory):
    """The slow tune config (6 chunks of 2 clusters) and its uninterrupted gains.h5."""
    root = tmp_path_factory.mktemp("slow-tune")
    cfg = slow_tune_config(root / "slow.toml")
    c = load_config(cfg)
    assert (c.tune.chunk, c.tune.n_jobs, c.cluster.k) == (2, 1, 12)
    folder = copy_folder(pipeline, root / "reference")
    (folder / "gains.h5").unlink()
    res = invoke("tune", "-c", cfg, "--artifacts", folder)
    assert res.exit_code == 0, res.output
    assert "resumed from checkpoint" not in res.stdout
    art = read_artifact(folder / "gains.h5", "tune")
    assert art.attrs["resumed_chunks"] == 0
    assert not list((folder / ".checkpoints").glob("tune-*"))
    return cfg, folder / "gains.h5"


@pytest.mark.parametrize("kill_after", [1, 3])
def test_sigkilled_tune_resumes_to_the_same_gains(slow, copy, tmp_path, kill_after):
    cfg, reference = slow
    n_chunks = 6
    (copy / "gains.h5").unlink()
    with open(tmp_path / "killed.out", "w") as out:
        proc = subprocess.Popen(tune_cmd(cfg, copy), stdout=out, stderr=subprocess.STDOUT,
                                env=dict(os.environ, **ENV), cwd=tmp_path)  # fmt: skip
    try:
        deadline = time.monotonic() + 600
        while len(chunk_files(copy)) < kill_after and proc.poll() is None:
            assert time.monotonic() < deadline, "tune made no progress"
            time.sleep(0.005)
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    killed = proc.returncode == -signal.SIGKILL
    assert_no_partial_gains(copy)
    done = len(chunk_files(copy))
    if not killed:  # finished before the kill landed: nothing to resume, but still a valid result
        warnings.warn(f"tune finished before SIGKILL (after {kill_after} chunks); resume not exercised")
        assert proc.returncode == 0, (tmp_path / "killed.out").read_text()
        done = 0
    else:
        assert kill_after <= done < n_chunks
        assert not (copy / "gains.h5").exists()  # the artifact is only written after the last chunk
    res = invoke("tune", "-c", cfg, "--artifacts", copy)
    if killed:
        assert_resumed_run(res, done)
    else:
        assert res.exit_code == 0, res.output
    art = read_artifact(copy / "gains.h5", "tune")
    assert art.attrs["resumed_chunks"] == done
    ref = read_artifact(reference, "tune")
    for name in ("Kp", "Kd", "beta"):
        assert np.array_equal(art[name], ref[name]), name
    # and every other dataset too
    a, b = datasets_of(copy / "gains.h5"), datasets_of(reference)
    assert set(a) == set(b)
    for name in a:
        assert np.array_equal(a[name], b[name]), name
    assert not list((copy / ".checkpoints").glob("tune-*")), "checkpoints left after a successful run"


# Run `aerogs tune`, but SIGKILL the process in the middle of writing gains.h5: after
# three of its datasets are in the temporary file (flushed to disk).
_KILL_DURING_WRITE = r"""
import os, signal, sys
import h5py
_create = h5py.Group.create_dataset
_count = [0]
def create_dataset(self, *args, **kwargs):
    d = _create(self, *args, **kwargs)
    if os.path.basename(self.file.filename).startswith(".gains.h5."):
        _count[0] += 1
        if _count[0] == 3:
            self.file.flush()
            os.kill(os.getpid(), signal.SIGKILL)
    return d
h5py.Group.create_dataset = create_dataset
sys.argv = ["aerogs"] + sys.argv[1:]
from aerogs_cli.cli import main
main()
"""


@pytest.mark.parametrize("previous", [True, False], ids=["over-old-gains", "no-old-gains"])
def test_sigkill_during_the_hdf5_write_leaves_no_partial_file(pipeline, copy, tmp_path, previous):
    gains = copy / "gains.h5"
    if previous:
        old = gains.read_bytes()
    else:
        gains.unlink()
    others = {k: v for k, v in snapshot(copy).items() if k != "gains.h5"}
    cmd = [sys.executable, "-c", _KILL_DURING_WRITE, "tune", "-c", str(CERTIFIED), "--artifacts", str(copy)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, **ENV), cwd=tmp_path, timeout=600)
    assert proc.returncode == -signal.SIGKILL, proc.stdout + proc.stderr
    # the kill hit the write itself: its temporary file is there
    assert list(copy.glob(".gains.h5.*.tmp")), sorted(p.name for p in copy.iterdir())
    assert_no_partial_gains(copy)
    if previous:
        assert gains.read_bytes() == old  # the previous artifact, untouched
    else:
        assert not gains.exists()
    after = snapshot(copy)
    for name, data in others.items():
        assert after[name] == data, name
    # both chunks were checkpointed before the write: the rerun only re-evaluates
    assert len(chunk_files(copy)) == 2
    res = invoke("tune", "-c", CERTIFIED, "--artifacts", copy)
    assert_resumed_run(res, 2)
    a, b = datasets_of(gains), datasets_of(pipeline / "gains.h5")
    assert set(a) == set(b)
    for name in a:
        assert np.array_equal(a[name], b[name]), name
    assert not list((copy / ".checkpoints").glob("tune-*"))


def test_resumed_tune_has_the_content_hash_of_an_uninterrupted_one(pipeline, copy, monkeypatch):
    from aerogs_cli.pipeline import run_stage
    from aerogs_cli.design.tuning.checkpoint import Checkpoints

    cfg = load_config(CERTIFIED)
    with monkeypatch.context() as m:  # a first run that keeps its checkpoints (as if killed after them)
        m.setattr(Checkpoints, "clear", lambda self: None)
        run_stage("tune", cfg, copy)
    assert len(chunk_files(copy)) == 2
    run_stage("tune", cfg, copy)
    art = read_artifact(copy / "gains.h5", "tune")
    assert art.attrs["resumed_chunks"] == 2
    assert art.content_sha256 == read_artifact(pipeline / "gains.h5", "tune").content_sha256


# --------------------------------------------------------------------------------------
# damaged artifacts
# --------------------------------------------------------------------------------------


def _truncate(p: Path, folder: Path):
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _corrupt(p: Path, folder: Path):
    p.write_bytes(np.random.default_rng(12345).bytes(p.stat().st_size))


def _empty(p: Path, folder: Path):
    p.write_bytes(b"")


#: another stage's artifact copied over the target
IMPOSTOR = {"samples.h5": "elbow.h5", "clusters.h5": "samples.h5", "bounds.h5": "clusters.h5", "gains.h5": "bounds.h5"}


def _wrong_stage(p: Path, folder: Path):
    shutil.copyfile(folder / IMPOSTOR[p.name], p)


def _old_schema(p: Path, folder: Path):
    with h5py.File(p, "r+") as f:
        f.attrs["schema_version"] = 0


def _stage_of_file(name: str) -> str:
    return next(s for s, fn in FILENAMES.items() if fn == name)


def _drop_dataset(p: Path, folder: Path):
    with h5py.File(p, "r+") as f:
        del f[REQUIRED_DATASETS[_stage_of_file(p.name)][0]]


DAMAGES = {
    "truncated": (_truncate, "truncated or corrupt"),
    "corrupt": (_corrupt, "truncated or corrupt"),
    "empty": (_empty, "truncated or corrupt"),
    "wrong-stage": (_wrong_stage, "expected stage"),
    "old-schema": (_old_schema, "schema version 0"),
    "dataset-deleted": (_drop_dataset, "lacks"),
}

# (damaged file, the command run next, the stage that makes the file)
NEXT = [
    ("samples.h5", "elbow", "sample"),
    ("clusters.h5", "bound", "cluster"),
    ("bounds.h5", "tune", "bound"),
    ("gains.h5", "validate", "tune"),
    ("gains.h5", "simulate", "tune"),
]


@pytest.mark.parametrize("damage", list(DAMAGES))
@pytest.mark.parametrize("target,command,maker", NEXT, ids=[f"{c}-reads-{t}" for t, c, _ in NEXT])
def test_damaged_input_exits_2_and_touches_nothing(copy, damage, target, command, maker):
    fn, what = DAMAGES[damage]
    fn(copy / target, copy)
    before = snapshot(copy)
    res = invoke(command, "-c", CERTIFIED, "--artifacts", copy)
    line = one_line(res)
    assert res.stdout.strip() == ""
    assert line.startswith("error: ")
    assert str(copy / target) in line
    assert f"`aerogs {maker} -c {CERTIFIED} --artifacts {copy}`" in line, line
    assert what in line, line
    if damage == "dataset-deleted":
        assert REQUIRED_DATASETS[maker][0] in line
    assert snapshot(copy) == before  # every other artifact, and the damaged one, byte-identical
    assert not list(copy.rglob("*.tmp"))


@pytest.mark.parametrize("damage", [d for d in DAMAGES if d != "wrong-stage"])
def test_inspect_of_a_damaged_file_exits_2_with_one_line(copy, damage):
    path = copy / "gains.h5"
    DAMAGES[damage][0](path, copy)
    line = one_line(invoke("inspect", path))
    assert str(path) in line


@pytest.mark.parametrize("stage", STAGES)
def test_inspect_of_a_valid_file_exits_0(pipeline, stage):
    path = pipeline / FILENAMES[stage]
    res = invoke("inspect", path)
    assert res.exit_code == 0, res.output
    assert f"stage '{stage}'" in res.stdout
    for name in REQUIRED_DATASETS[stage]:
        assert name in res.stdout


# --------------------------------------------------------------------------------------
# bad command-line input
# --------------------------------------------------------------------------------------


def test_run_until_unknown_stage_exits_2(tmp_path):
    folder = tmp_path / "never"
    line = one_line(invoke("run", "-c", CERTIFIED, "--artifacts", folder, "--until", "nosuchstage"))
    assert "--until" in line and "nosuchstage" in line
    assert not folder.exists()


def test_simulate_unknown_controller_exits_2_naming_the_field(copy):
    before = snapshot(copy)
    line = one_line(invoke("simulate", "-c", CERTIFIED, "--artifacts", copy, "--controller", "nosuch"))
    assert "simulate.controller" in line
    assert snapshot(copy) == before


@pytest.mark.parametrize("command", [["config"], ["run"], ["status"], ["tune"], ["simulate", "--compare"]])
def test_missing_config_file_exits_2(tmp_path, command):
    missing = tmp_path / "nope.toml"
    artifacts = [] if command == ["config"] else ["--artifacts", tmp_path / "arts"]
    line = one_line(invoke(*command, "-c", missing, *artifacts))
    assert "not found" in line and str(missing) in line
    assert not (tmp_path / "arts").exists()


# --------------------------------------------------------------------------------------
# invalid configs of the later sections (test_config covers model and sample)
# --------------------------------------------------------------------------------------

# (TOML text, fragments the one-line message must contain)
INVALID = [
    ("[tune]\nkp_bounds = [3000.0, 10.0]\n", ["tune", "kp_bounds"]),
    ("[tune]\nkd_bounds = [5.0, 5.0]\n", ["tune", "kd_bounds"]),
    ("[tune]\npopulation = 2\n", ["tune.population"]),
    ("[tune]\nelite = 50\n", ["tune", "elite"]),
    ("[tune]\nmethod = \"pso\"\n", ["tune.method"]),
    ("[tune]\nchunk = 0\n", ["tune.chunk"]),
    ("[cluster]\nk = 0\n", ["cluster.k"]),
    ("[cluster]\nk = \"auto\"\n", ["cluster.k"]),
    ("[cluster]\nfeatures = \"raw\"\n", ["cluster.features"]),
    ("[bound]\npercentile = 120\n", ["bound.percentile"]),
    ("[bound]\nformulation = \"other\"\n", ["bound.formulation"]),
    ("[elbow]\nk_min = 40\nk_max = 10\n", ["elbow", "k_min"]),
    ("[scheduler]\nweights = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n", ["scheduler.weights"]),
    ("[scheduler]\nweights = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n", ["scheduler", "weight"]),
    ("[scheduler]\nk_neighbors = 0\n", ["scheduler.k_neighbors"]),
    ("[simulate]\nplant_rate = 1000.0\ncontrol_rate = 300.0\n", ["simulate", "plant_rate", "control_rate"]),
    ("[simulate]\ncontroller = \"pid\"\n", ["simulate.controller"]),
    ("[simulate]\ndisturbance_start = 2.0\ndisturbance_end = 1.0\n", ["simulate", "disturbance_end"]),
    ("[scenario]\npayload = [{ t = 0.5, mass = 0.25, dims = [0.1, 0.02, 0.02] }]\n", ["scenario", "payload", "t = 0"]),
    ("[scenario.eps1]\ntype = \"waypoints\"\ntimes = [0.0, 2.0, 1.0]\nvalues = [0.0, 1.0, 0.0]\n",
     ["scenario.eps1", "waypoint times must increase"]),
    ("[validate]\nmin_envelope_coverage = 2\n", ["validate.min_envelope_coverage"]),
    ("[validate]\nmin_mu_coverage = -0.1\n", ["validate.min_mu_coverage"]),
    ("[validate]\nenvelope_samples = 0\n", ["validate.envelope_samples"]),
    ("[envelope]\njoint_low = 0.5\njoint_high = 0.5\n", ["envelope", "joint_low must be below joint_high"]),
    ("[validate]\nmc_scenarios = -1\n", ["validate.mc_scenarios"]),
]  # fmt: skip


@pytest.mark.parametrize("text,fragments", INVALID, ids=[f"bad{i}" for i in range(len(INVALID))])
def test_invalid_config_exits_2_naming_the_field(tmp_path, text, fragments):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    line = one_line(invoke("config", "-c", path))
    assert line.startswith(f"error: invalid config {path}: ")
    for frag in fragments:
        assert frag in line, (frag, line)


def test_invalid_value_in_a_quick_variant_is_refused_by_every_command(pipeline, tmp_path):
    path = variant(tmp_path / "bad-quick.toml", {"tune.population": 2})
    before = snapshot(pipeline)
    for command in (["config"], ["status"], ["run"], ["tune"]):
        args = list(command) + ["-c", path] + ([] if command == ["config"] else ["--artifacts", pipeline])
        line = one_line(invoke(*args))
        assert "tune.population" in line, (command, line)
    assert snapshot(pipeline) == before


# --------------------------------------------------------------------------------------
# a full disk: one line naming the file, exit 2, nothing partial left
# --------------------------------------------------------------------------------------


@pytest.fixture
def small_disk(tmp_path):
    """A 4 MB tmpfs mounted under ``tmp_path`` for the test (unmounted after it, even on a
    failure), so that a real write hits ENOSPC."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("a full disk needs a tmpfs mount: run as root (CI does)")
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield mnt
    finally:
        if subprocess.run(["umount", str(mnt)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(mnt)], check=True)


def fill(disk: Path, leave: int = 0) -> None:
    """Fill ``disk`` with one file until a write fails (ENOSPC), then free ``leave`` bytes."""
    fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT, 0o600)
    try:
        for block in (1 << 20, 1 << 16, 1 << 12, 1):
            try:
                while True:
                    os.write(fd, b"\0" * block)
            except OSError as exc:
                assert exc.errno == 28, exc  # ENOSPC
        if leave:
            os.ftruncate(fd, max(0, os.fstat(fd).st_size - leave))
    finally:
        os.close(fd)


def full_line(path: Path) -> str:
    return f"error: cannot write {path}: no space left on the device"


def temporaries(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if ".tmp" in p.name)


SIMULATE_OUTPUTS = ("simulation.h5", "tracking.png", "clusters.png", "rmse.png")

# (command, outputs removed from the copy first, bytes left free, the file the line names)
FULL_DISK = [
    # nothing left: refused at the lock file, before any work
    ("simulate", (), 0, ".aerogs.lock"),
    ("tune", ("gains.h5",), 0, ".aerogs.lock"),
    # room for the lock, not for the artifact (the previous one stays as it was)
    ("simulate", (), 96_000, "simulation.h5"),
    ("cluster", (), 8_000, "clusters.h5"),
    ("simulate", ("simulation.h5",), 96_000, "simulation.h5"),
    # room for the artifact, not for its figures: the artifact is whole, its figures are
    # not recorded (status: remake), no temporary file
    ("simulate", SIMULATE_OUTPUTS, 480_000, "tracking.png"),
    # export: nothing of the folder is left
    ("export", (), 0, "export/aerogs.h"),
    ("export", (), 30_000, "export/aerogs.c"),
]  # fmt: skip


@pytest.mark.parametrize("command,removed,leave,named", FULL_DISK,
                         ids=[f"{c}-{n.replace('/', '-')}-{r and 'removed' or 'kept'}" for c, r, _, n in FULL_DISK])  # fmt: skip
def test_full_disk_is_one_line_naming_the_file(pipeline, small_disk, command, removed, leave, named):
    folder = copy_folder(pipeline, small_disk / "arts")
    for name in removed:
        (folder / name).unlink()
    before = snapshot(folder)
    fill(small_disk, leave)
    res = invoke(command, "-c", CERTIFIED, "--artifacts", folder)
    assert one_line(res) == full_line(folder / named)
    assert temporaries(folder) == []
    after = snapshot(folder)
    changed = {k for k in set(before) | set(after) if before.get(k) != after.get(k)}
    if named == "tracking.png":  # the artifact was written whole before the figure failed
        assert changed == {"simulation.h5", ".outputs/simulation.h5.json"}, changed
        read_artifact(folder / "simulation.h5", "simulate")
        from aerogs_cli.pipeline import status

        row = {r.stage: r for r in status(load_config(CERTIFIED), folder)}["simulate"]
        assert row.state == "stale" and "no record" in "; ".join(row.reasons)
    else:
        assert changed == set(), changed  # every file as it was; no half artifact
    assert not (folder / "export").exists()


def test_full_disk_in_a_fresh_folder_leaves_no_folder(small_disk):
    folder = small_disk / "fresh"
    fill(small_disk, 32_000)  # the lock file fits, samples.h5 (136 kB) does not
    res = invoke("sample", "-c", CERTIFIED, "--artifacts", folder)
    assert one_line(res) == full_line(folder / "samples.h5")
    assert not folder.exists()


def test_full_disk_export_keeps_the_previous_export(pipeline, small_disk):
    folder = copy_folder(pipeline, small_disk / "arts")
    assert invoke("export", "-c", CERTIFIED, "--artifacts", folder).exit_code == 0
    before = snapshot(folder / "export")
    fill(small_disk)
    res = invoke("export", "-c", CERTIFIED, "--artifacts", folder)
    assert one_line(res) == full_line(folder / "export" / "aerogs.h")
    assert snapshot(folder / "export") == before  # not a mix of old and new files
    assert temporaries(folder) == []


def test_full_disk_in_a_real_process_exits_2_without_hdf5_tracebacks(small_disk, tmp_path):
    """Was six HDF5 tracebacks, then a segfault (exit 139) closing the file at exit."""
    folder = small_disk / "fresh"
    fill(small_disk, 32_000)
    proc = subprocess.run([sys.executable, "-m", "aerogs_cli", "sample", "-c", str(CERTIFIED), "--artifacts", str(folder)],
                          capture_output=True, text=True, env=dict(os.environ, **ENV), cwd=tmp_path, timeout=300)  # fmt: skip
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert proc.stdout == ""
    assert proc.stderr.strip() == full_line(folder / "samples.h5")
    assert not folder.exists()


# --------------------------------------------------------------------------------------
# SIGTERM (``timeout``, a service manager): like Ctrl-C, one line, exit 143
# --------------------------------------------------------------------------------------

# Run `aerogs simulate`, and send this process SIGTERM while simulation.h5 is being written
# (after three of its datasets).
_TERM_DURING_WRITE = r"""
import os, signal, sys
import h5py
_create = h5py.Group.create_dataset
_count = [0]
def create_dataset(self, *args, **kwargs):
    d = _create(self, *args, **kwargs)
    if os.path.basename(self.file.filename).startswith(".simulation.h5."):
        _count[0] += 1
        if _count[0] == 3:
            os.kill(os.getpid(), signal.SIGTERM)
    return d
h5py.Group.create_dataset = create_dataset
sys.argv = ["aerogs"] + sys.argv[1:]
from aerogs_cli.cli import main
main()
"""


def test_sigterm_during_the_write_removes_the_temporary_file(copy, tmp_path):
    """Before: the default action of SIGTERM left the .simulation.h5.*.tmp and said nothing."""
    before = snapshot(copy)
    cmd = [sys.executable, "-c", _TERM_DURING_WRITE, "simulate", "-c", str(CERTIFIED), "--artifacts", str(copy)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, **ENV), cwd=tmp_path, timeout=600)
    assert proc.returncode == 143, (proc.returncode, proc.stderr)
    assert proc.stderr == "terminated\n"
    assert not list(copy.rglob("*.tmp*")), sorted(p.name for p in copy.iterdir())
    assert snapshot(copy) == before  # the previous simulation.h5 and figures, untouched


def test_sigterm_of_a_tune_stops_it_cleanly(slow, copy, tmp_path):
    """``timeout``'s signal in the middle of a stage: exit 143, one line, workers and
    temporary files gone, the checkpoints kept for the next run."""
    cfg, _ = slow
    (copy / "gains.h5").unlink()
    with open(tmp_path / "term.out", "w") as out, open(tmp_path / "term.err", "w") as err:
        proc = subprocess.Popen(tune_cmd(cfg, copy), stdout=out, stderr=err, env=dict(os.environ, **ENV), cwd=tmp_path)
    try:
        deadline = time.monotonic() + 600
        while not chunk_files(copy) and proc.poll() is None:
            assert time.monotonic() < deadline, "tune made no progress"
            time.sleep(0.01)
        if proc.poll() is not None:
            pytest.skip("tune finished before the first checkpoint was seen")
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 143, (tmp_path / "term.err").read_text()
    assert (tmp_path / "term.err").read_text() == "terminated\n"
    assert not (copy / "gains.h5").exists()
    assert not list(copy.rglob("*.tmp*"))
    assert chunk_files(copy)  # kept: the rerun resumes from them


# --------------------------------------------------------------------------------------
# a closed stdout (``aerogs run ... | head -5``): the work goes on, its exit code stands
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [["run", "--until", "cluster"], ["sample"]], ids=["run", "sample"])
def test_closed_stdout_does_not_lose_the_work(tmp_path, command):
    """Before: rich exited with 1 (the design-check code) at the first write to the
    closed pipe, after sample, without a word."""
    folder = tmp_path / "arts"
    cmd = [sys.executable, "-m", "aerogs_cli", *command, "-c", str(CERTIFIED), "--artifacts", str(folder)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ, **ENV), cwd=tmp_path)
    try:
        first = proc.stdout.readline()  # like `head -1`: read a line, then close the pipe
        proc.stdout.close()
        err = proc.stderr.read().decode()
        code = proc.wait(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert first.strip(), "nothing was printed"
    assert code == 0, err
    assert all(ln.startswith("  ") for ln in err.splitlines()), err  # progress lines only: no error, no traceback
    stages = ("sample", "elbow", "cluster") if command[0] == "run" else ("sample",)
    for stage in stages:
        read_artifact(folder / FILENAMES[stage], stage)
    assert not list(folder.rglob("*.tmp*"))


# --------------------------------------------------------------------------------------
# no C compiler, a broken compiler, a cache that cannot be written
# --------------------------------------------------------------------------------------

COMPILERS = ("cc", "gcc", "clang", "c99", "c89", "tcc")


def is_compiler(name: str) -> bool:
    return name in COMPILERS or name.startswith(("gcc-", "clang-")) or name.endswith(("-gcc", "-cc")) or "-gcc-" in name


@pytest.fixture
def no_compiler(tmp_path, monkeypatch):
    """PATH without any C compiler (every other program of PATH linked into one folder)."""
    bin_dir = tmp_path / "bin-no-cc"
    bin_dir.mkdir()
    for d in os.environ.get("PATH", "").split(os.pathsep):
        if os.path.isdir(d):
            for name in os.listdir(d):
                if not is_compiler(name) and not (bin_dir / name).exists():
                    (bin_dir / name).symlink_to(Path(d) / name)
    monkeypatch.setenv("PATH", str(bin_dir))
    monkeypatch.delenv("CC", raising=False)
    return bin_dir


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("AEROGS_CACHE", str(cache))
    return cache


def no_cc_line(cache: Path) -> str:
    return ("error: no C compiler: 'cc' not found (install gcc or clang, set CC, or use the Python engine: "
            f"[simulate] engine = \"python\"; the cache {cache} (AEROGS_CACHE) holds no build of these sources)")  # fmt: skip


@pytest.mark.parametrize("command", [["run"], ["run", "--force"], ["validate"], ["simulate"], ["simulate", "--compare"]])
def test_no_compiler_is_refused_before_any_work(copy, no_compiler, empty_cache, command):
    """Before: the default engine failed only at validate, after every earlier stage
    (about 3.6 min on the paper config)."""
    cfg = CERTIFIED
    if command == ["run"]:  # every stage to do, in a fresh folder: nothing is made
        folder = copy.parent / "fresh"
    else:
        folder = copy
    before = snapshot(copy)
    res = invoke(*command, "-c", cfg, "--artifacts", folder)
    assert one_line(res) == no_cc_line(empty_cache)
    assert snapshot(copy) == before
    assert not (copy.parent / "fresh").exists()


def test_no_compiler_with_every_stage_fresh_is_fine(copy, no_compiler, empty_cache):
    res = invoke("run", "-c", CERTIFIED, "--artifacts", copy)
    assert res.exit_code == 0, res.output
    assert "every stage is fresh" in res.stdout


def test_no_compiler_and_the_python_engine_flies(copy, no_compiler, empty_cache, tmp_path):
    cfg = variant(tmp_path / "python-engine.toml", {"simulate.engine": "python"})
    res = invoke("simulate", "-c", cfg, "--artifacts", copy)
    assert res.exit_code == 0, res.output
    assert read_artifact(copy / "simulation.h5", "simulate").attrs["engine"] == "python"


def test_a_cached_library_is_used_without_a_compiler(copy, tmp_path, monkeypatch):
    """Before: the compiler was looked up first, and a library already in the cache refused."""
    monkeypatch.setenv("AEROGS_CACHE", str(tmp_path / "cache"))
    from aerogs_cli.flight.build import load_runtime

    built = load_runtime("double").path  # built with the compiler
    bin_dir = tmp_path / "bin-no-cc"
    bin_dir.mkdir()
    for d in os.environ["PATH"].split(os.pathsep):
        if os.path.isdir(d):
            for name in os.listdir(d):
                if not is_compiler(name) and not (bin_dir / name).exists():
                    (bin_dir / name).symlink_to(Path(d) / name)
    monkeypatch.setenv("PATH", str(bin_dir))
    monkeypatch.setattr("aerogs_cli.flight.build._LOADED", {})  # as in a new process
    assert load_runtime("double").path == built
    res = invoke("simulate", "-c", CERTIFIED, "--artifacts", copy)
    assert res.exit_code == 0, res.output
    assert read_artifact(copy / "simulation.h5", "simulate").attrs["engine"] == "compiled"


def test_a_failing_compiler_shows_why(copy, empty_cache, monkeypatch):
    """Before: CC=/bin/false ended in an empty ``: ``."""
    import re

    monkeypatch.setenv("CC", "/bin/false")
    before = snapshot(copy)
    line = one_line(invoke("simulate", "-c", CERTIFIED, "--artifacts", copy))
    pattern = (rf"error: C compiler '/bin/false' failed building libaerogs-double-[0-9a-f]{{20}}-[0-9a-f]{{20}}\.so "
               rf"in the cache {re.escape(str(empty_cache))} \(AEROGS_CACHE\): it exited with status 1 without a message")  # fmt: skip
    assert re.fullmatch(pattern, line), line
    assert snapshot(copy) == before
    assert list(empty_cache.iterdir()) == []  # no temporary file left in the cache


def test_a_compiler_error_is_its_own_first_error_line(tmp_path, monkeypatch):
    from aerogs_cli.core.errors import CompilerError
    from aerogs_cli.core.toolchain import compile_shared

    src = tmp_path / "broken.c"
    src.write_text("int f(void) { return undeclared_name; }\n")
    with pytest.raises(CompilerError) as info:
        compile_shared([src], tmp_path / "cache" / "libbroken.so")
    text = str(info.value)
    assert text.startswith(f"C compiler 'cc' failed building libbroken.so in the cache {tmp_path / 'cache'} (AEROGS_CACHE): ")
    assert "undeclared_name" in text and "error" in text
    assert list((tmp_path / "cache").iterdir()) == []


def test_a_full_cache_disk_names_the_cache(copy, small_disk, monkeypatch):
    """Before: only the linker's last words, ``ld returned 1``."""
    cache = small_disk / "cache"
    monkeypatch.setenv("AEROGS_CACHE", str(cache))
    fill(small_disk)
    before = snapshot(copy)
    line = one_line(invoke("simulate", "-c", CERTIFIED, "--artifacts", copy))
    assert line == (f"error: cannot write the compiled-library cache {cache}: no space left on the device "
                    "(set AEROGS_CACHE to another folder)")  # fmt: skip
    assert snapshot(copy) == before
    assert list(cache.iterdir()) == []


def test_a_cache_that_is_not_a_folder_names_it(copy, tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("AEROGS_CACHE", str(blocker / "cache"))
    line = one_line(invoke("simulate", "-c", CERTIFIED, "--artifacts", copy))
    assert line == (f"error: cannot write the compiled-library cache {blocker / 'cache'}: a part of the path is a file, "
                    "not a folder (set AEROGS_CACHE to another folder)")  # fmt: skip


def test_a_damaged_cached_library_names_it(copy, tmp_path, monkeypatch):
    monkeypatch.setenv("AEROGS_CACHE", str(tmp_path / "cache"))
    from aerogs_cli.flight.build import load_runtime

    path = load_runtime("double").path
    head = path.read_bytes()[:1000]
    path.unlink()  # a new file: the loaded one stays mapped in this process
    path.write_bytes(head)
    before = snapshot(copy)
    proc = subprocess.run([sys.executable, "-m", "aerogs_cli", "simulate", "-c", str(CERTIFIED), "--artifacts", str(copy)],
                          capture_output=True, text=True, env=dict(os.environ, **ENV), cwd=tmp_path, timeout=300)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert "\n" not in line and proc.stdout == ""
    assert line.startswith(f"error: cannot load the cached library {path} (")
    assert line.endswith("): delete it, or set AEROGS_CACHE to another folder")
    assert snapshot(copy) == before
