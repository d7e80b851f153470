"""The whole pipeline through ``aerogs run``: artifacts, freshness, exact staleness,
determinism (forced reruns, ``n_jobs``) and the artifacts-folder lock.

One ``aerogs run`` of the quick config (session-wide, shared with ``test_faults``
through :func:`tests.helpers.quick_pipeline`) feeds every test; tests that write into a folder work
on a private copy, so the shared folder stays exactly as ``aerogs run`` left it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from aerogs_cli.artifacts import FILENAMES, STAGES, read_artifact
from aerogs_cli.core.config import load_config
from aerogs_cli.pipeline import REGISTRY, artifacts_lock, run_stage, status

from .conftest import CERTIFIED
from .helpers import (
    ALL,
    ARTIFACTS,
    ENV,
    FIGURES,
    LOCK,
    PNG,
    assert_same_datasets,
    copy_folder,
    datasets_of,
    invoke,
    one_line,
    quick_pipeline,
    slow_tune_config,
    snapshot,
    stage_lines,
    variant,
)



# --------------------------------------------------------------------------------------
# aerogs run: every artifact, then nothing to do
# --------------------------------------------------------------------------------------


def test_run_makes_every_artifact_and_figure(tmp_path_factory):
    folder, res = quick_pipeline(tmp_path_factory)
    assert res.exit_code == 0, res.output
    assert res.exception is None
    # every stage ran, in pipeline order, because its artifact was missing
    assert stage_lines(res.stdout) == [(s, "not made yet") for s in STAGES]
    for stage in STAGES:
        path = folder / FILENAMES[stage]
        assert f"wrote {path}" in res.stdout
        art = read_artifact(path, stage)
        assert art.stage == stage
    for name in FIGURES:
        p = folder / name
        assert p.is_file(), name
        assert p.read_bytes()[:8] == PNG, name
        assert p.stat().st_size > 1000, name
    # no temporary file left, and tune's checkpoints dropped once gains.h5 was written
    assert not [p for p in folder.rglob("*.tmp")]
    assert not list((folder / ".checkpoints").glob("tune-*"))


def test_every_input_recorded_is_the_artifact_on_disk(pipeline):
    arts = {s: read_artifact(pipeline / FILENAMES[s], s) for s in STAGES}
    for stage, art in arts.items():
        recorded = {d["stage"]: d["content_sha256"] for d in art.inputs}
        assert set(recorded) == set(REGISTRY[stage].inputs_for(load_config(CERTIFIED))), stage
        for up, sha in recorded.items():
            assert sha == arts[up].content_sha256, (stage, up)


def test_second_run_does_nothing_and_touches_nothing(pipeline):
    before = snapshot(pipeline, with_stat=True)
    res = invoke("run", "-c", CERTIFIED, "--artifacts", pipeline)
    assert res.exit_code == 0, res.output
    assert stage_lines(res.stdout) == []
    assert "every stage is fresh; nothing to do" in res.stdout
    after = snapshot(pipeline, with_stat=True)
    assert set(after) == set(before)
    for name in before:
        assert after[name] == before[name], name  # bytes, mtime and inode
    # status (command and library) agrees: seven fresh stages
    res = invoke("status", "-c", CERTIFIED, "--artifacts", pipeline)
    assert res.exit_code == 0, res.output
    rows = [ln for ln in res.stdout.splitlines() if ln.startswith("│")]
    states = {ln.split("│")[1].strip(): ln.split("│")[2].strip() for ln in rows}
    assert states == {s: "fresh" for s in STAGES}
    st = status(load_config(CERTIFIED), pipeline)
    assert [r.stage for r in st] == list(STAGES)
    assert all(r.state == "fresh" and r.reasons == () for r in st)


# --------------------------------------------------------------------------------------
# staleness is exact
# --------------------------------------------------------------------------------------

def S(section: str) -> str:
    return f"config section [{section}] changed"


def V(value: str) -> str:
    return f"config value {value} changed"


FROM_CLUSTER = frozenset({"cluster", "bound", "tune", "validate", "simulate"})
FROM_BOUND = frozenset({"bound", "tune", "validate", "simulate"})
FROM_TUNE = frozenset({"tune", "validate", "simulate"})
RUNS = frozenset({"validate", "simulate"})

# (dotted key, new value, stages expected stale, {stage: reasons naming the change itself});
# every other stale stage must give exactly "input <file> will be remade" for each of its
# stale inputs (as the registry declares them, aerogs_cli/stages/*.py).  The config is
# tests/certified.toml (cluster.k an integer, so cluster does not read elbow.h5).
STALENESS = [
    ("sample.seed", 1, ALL, {"sample": [S("sample")]}),
    ("envelope.body_rate", 0.4, ALL, {"sample": [S("envelope")], "bound": [S("envelope")], "validate": [S("envelope")]}),
    ("model.m_uav", 4.6, ALL,
     {"sample": [S("model")], "bound": [S("model")], "tune": [S("model")], "validate": [S("model")],
      "simulate": [S("model")]}),
    ("elbow.k_step", 6, {"elbow"}, {"elbow": [S("elbow")]}),
    ("elbow.seed", 1, {"elbow"}, {"elbow": [S("elbow")]}),
    ("cluster.k", 10, FROM_CLUSTER, {"cluster": [S("cluster")]}),
    ("cluster.k", "elbow", FROM_CLUSTER, {"cluster": [S("cluster"), "now also reads elbow.h5"]}),
    ("cluster.seed", 3, FROM_CLUSTER, {"cluster": [S("cluster")]}),
    ("cluster.w_n", 0.5, FROM_CLUSTER | {"elbow"}, {"elbow": [V("cluster.w_n")], "cluster": [S("cluster")]}),
    ("bound.percentile", 95.0, FROM_BOUND | {"elbow"}, {"elbow": [V("bound.percentile")], "bound": [V("bound.percentile")]}),
    ("bound.bias", "constant", FROM_CLUSTER | {"elbow"},
     {"elbow": [V("bound.bias")], "cluster": [V("bound.bias")], "bound": [V("bound.bias")]}),
    ("bound.calibration_seed", 4, FROM_BOUND, {"bound": [V("bound.calibration_seed")]}),
    ("bound.alpha", 0.02, FROM_BOUND, {"bound": [V("bound.alpha")]}),
    ("bound.gamma_m_target", 0.7, {"elbow"}, {"elbow": [V("bound.gamma_m_target")]}),
    ("elbow.n_jobs", 2, set(), {}),
    ("tune.n_jobs", 2, set(), {}),
    ("bound.n_jobs", 2, set(), {}),
    ("tune.chunk", 5, set(), {}),
    ("validate.n_jobs", 2, set(), {}),
    ("scheduler.n_candidates", 40, set(), {}),
    ("scheduler.weights", [2.0] + [1.0] * 11, FROM_BOUND,
     {"bound": [V("scheduler.weights")], "validate": [S("scheduler")], "simulate": [S("scheduler")]}),
    ("scheduler.k_neighbors", 3, RUNS, {"validate": [S("scheduler")], "simulate": [S("scheduler")]}),
    # validate reads gains.h5 and tune's frequency grid, not the rest of [tune]; simulate
    # reads gains.h5 only
    ("tune.generations", 20, FROM_TUNE, {"tune": [S("tune")]}),
    ("tune.n_grid", 60, FROM_TUNE, {"tune": [S("tune")], "validate": [V("tune.n_grid")]}),
    ("validate.mc_scenarios", 3, {"validate"}, {"validate": [S("validate")]}),
    ("validate.envelope_samples", 500, {"validate"}, {"validate": [S("validate")]}),
    ("simulate.noise_q", 1e-3, {"simulate"}, {"simulate": [S("simulate")]}),
    ("simulate.plant_rate", 1000.0, RUNS, {"validate": [V("simulate.plant_rate")], "simulate": [S("simulate")]}),
    ("simulate.comparison", True, {"simulate"}, {"simulate": [S("simulate")]}),
    # validate's Monte Carlo runs on the configured engine (same results to rounding only)
    ("simulate.engine", "python", RUNS, {"validate": [V("simulate.engine")], "simulate": [S("simulate")]}),
    # validate flies the built-in hover scenario and draws from the envelope: not [scenario]
    ("scenario.duration", 2.5, {"simulate"}, {"simulate": [S("scenario")]}),
    ("simulate.strict_envelope", True, set(), {}),
]  # fmt: skip
IDS = [f"{k}={v if not isinstance(v, list) else 'list'}" for k, v, *_ in STALENESS]


def _closure(key: str, cfg) -> set[str]:
    """Stages made stale by changing ``key``, derived from the registry's declarations."""
    section, *rest = key.split(".")
    attr = ".".join(["validation" if section == "validate" else section, *rest])
    stale: set[str] = set()
    for stage in STAGES:  # pipeline order is a topological order
        spec = REGISTRY[stage]
        ignored = attr in spec.ignore
        direct = not ignored and any(attr == d or attr.startswith(d + ".") for d in spec.sections)
        if direct or any(u in stale for u in spec.inputs_for(cfg)):
            stale.add(stage)
    return stale


@pytest.mark.parametrize("key,value,expected,direct", STALENESS, ids=IDS)
def test_table_agrees_with_the_declared_dag(cert_cfg, tmp_path, key, value, expected, direct):
    cfg = load_config(variant(tmp_path / "v.toml", {key: value}))
    assert _closure(key, cfg) == set(expected)


def test_unchanged_config_rewritten_is_all_fresh(pipeline, tmp_path, cert_cfg):
    cfg = load_config(variant(tmp_path / "same.toml", {}))
    assert cfg == cert_cfg
    assert all(r.state == "fresh" for r in status(cfg, pipeline))


@pytest.mark.parametrize("key,value,expected,direct", STALENESS, ids=IDS)
def test_single_change_makes_exactly_these_stages_stale(pipeline, tmp_path, cert_cfg, key, value, expected, direct):
    path = variant(tmp_path / "v.toml", {key: value})
    cfg = load_config(path)
    assert cfg != cert_cfg
    rows = {r.stage: r for r in status(cfg, pipeline)}
    assert list(rows) == list(STAGES)
    stale = {s for s, r in rows.items() if r.state == "stale"}
    assert stale == set(expected), {s: r.reasons for s, r in rows.items()}
    for stage, r in rows.items():
        if stage not in expected:
            assert r.state == "fresh" and r.reasons == (), (stage, r)
            continue
        want = set(direct.get(stage, ()))
        want |= {f"input {FILENAMES[u]} will be remade" for u in REGISTRY[stage].inputs_for(cfg) if u in expected}
        assert set(r.reasons) == want, (stage, r.reasons)
        assert len(r.reasons) == len(want), (stage, r.reasons)
    # and the command names the same reasons
    res = invoke("status", "-c", path, "--artifacts", pipeline)
    assert res.exit_code == 0, res.output
    for stage in expected:
        line = next(ln for ln in res.stdout.splitlines() if ln.startswith(f"│ {stage} "))
        assert "stale" in line
        for reason in direct.get(stage, ()):
            assert reason in line, (stage, line)


def test_elbow_choice_feeds_cluster_when_k_is_elbow(copy, tmp_path):
    """With cluster.k = "elbow", a change of the sweep makes clusters.h5 stale through elbow.h5."""
    cfg_e = load_config(variant(tmp_path / "k-elbow.toml", {"cluster.k": "elbow"}))
    run_stage("cluster", cfg_e, copy)
    c = read_artifact(copy / "clusters.h5", "cluster")
    e = read_artifact(copy / "elbow.h5", "elbow")
    assert c.attrs["k"] == e.attrs["chosen_k"]
    assert {d["stage"] for d in c.inputs} == {"sample", "elbow"}
    rows = {r.stage: r for r in status(cfg_e, copy)}
    assert rows["elbow"].state == rows["cluster"].state == "fresh"
    # the sweep changes: elbow stale by its section, cluster because elbow.h5 will be remade
    cfg_s = load_config(variant(tmp_path / "k-elbow-step.toml", {"cluster.k": "elbow", "elbow.k_step": 6}))
    rows = {r.stage: r for r in status(cfg_s, copy)}
    assert rows["elbow"].reasons == (S("elbow"),)
    assert rows["cluster"].reasons == ("input elbow.h5 will be remade",)
    assert rows["sample"].state == "fresh"
    # once elbow is remade (other K values), cluster's recorded input no longer matches
    run_stage("elbow", cfg_s, copy)
    rows = {r.stage: r for r in status(cfg_s, copy)}
    assert rows["elbow"].state == "fresh"
    assert rows["cluster"].reasons == ("input elbow.h5 changed",)


# --------------------------------------------------------------------------------------
# --until, --force, determinism
# --------------------------------------------------------------------------------------


def test_run_until_cluster_runs_only_the_first_three(pipeline, tmp_path):
    folder = tmp_path / "fresh"
    res = invoke("run", "-c", CERTIFIED, "--artifacts", folder, "--until", "cluster")
    assert res.exit_code == 0, res.output
    assert stage_lines(res.stdout) == [("sample", "not made yet"), ("elbow", "not made yet"), ("cluster", "not made yet")]
    made = {p.name for p in folder.iterdir() if p.is_file() and p.name != LOCK}
    assert made == {"samples.h5", "elbow.h5", "clusters.h5", "elbow.png"}
    rows = {r.stage: r.state for r in status(load_config(CERTIFIED), folder)}
    assert rows == {"sample": "fresh", "elbow": "fresh", "cluster": "fresh", "bound": "missing",
                    "tune": "missing", "validate": "missing", "simulate": "missing"}  # fmt: skip
    # same config, another folder: the same content
    for stage in ("sample", "elbow", "cluster"):
        a = read_artifact(folder / FILENAMES[stage], stage)
        b = read_artifact(pipeline / FILENAMES[stage], stage)
        assert a.content_sha256 == b.content_sha256, stage


@pytest.fixture(scope="module")
def forced(pipeline, tmp_path_factory):
    """A copy of the quick folder after ``aerogs run --force``: (folder, result, stat before)."""
    folder = copy_folder(pipeline, tmp_path_factory.mktemp("forced") / "arts")
    before = snapshot(folder, with_stat=True)
    return folder, invoke("run", "-c", CERTIFIED, "--artifacts", folder, "--force"), before


#: Wall-clock measurements stored by simulate (the controller's compute time per step).
WALL_CLOCK = {"simulate": {"compute_time"}}


def test_run_force_reruns_everything(forced):
    folder, res, before = forced
    assert res.exit_code == 0, res.output
    assert stage_lines(res.stdout) == [(s, "forced") for s in STAGES]
    after = snapshot(folder, with_stat=True)
    for name in ARTIFACTS:  # replaced atomically: a new inode
        assert after[name][2] != before[name][2], f"{name} was not rewritten"
    for name in FIGURES:  # drawn in place
        assert after[name][1] != before[name][1], f"{name} was not redrawn"
    assert all(r.state == "fresh" for r in status(load_config(CERTIFIED), folder))


def test_forced_rerun_gives_identical_datasets(forced, pipeline):
    folder, res, _ = forced
    assert res.exit_code == 0, res.output
    for stage in STAGES:
        a, b = datasets_of(folder / FILENAMES[stage]), datasets_of(pipeline / FILENAMES[stage])
        assert set(a) == set(b), stage
        for name in set(a) - WALL_CLOCK.get(stage, set()):
            assert a[name].dtype == b[name].dtype, (stage, name)
            assert np.array_equal(a[name], b[name], equal_nan=a[name].dtype.kind == "f"), (stage, name)


@pytest.mark.parametrize("stage", [s for s in STAGES if s != "simulate"])
def test_forced_rerun_gives_identical_content_hash(forced, pipeline, stage):
    folder, res, _ = forced
    assert res.exit_code == 0, res.output
    a = read_artifact(folder / FILENAMES[stage], stage)
    b = read_artifact(pipeline / FILENAMES[stage], stage)
    assert a.content_sha256 == b.content_sha256


def test_forced_rerun_gives_identical_simulation_hash(forced, pipeline):
    folder, res, _ = forced
    assert res.exit_code == 0, res.output
    a = read_artifact(folder / "simulation.h5", "simulate")
    b = read_artifact(pipeline / "simulation.h5", "simulate")
    assert a.content_sha256 == b.content_sha256


@pytest.fixture(scope="module")
def jobs2(pipeline, tmp_path_factory):
    """elbow, bound and tune again with n_jobs = 2, in a copy of the quick folder (made with n_jobs = 1)."""
    one = load_config(CERTIFIED)
    assert one.elbow.n_jobs == 1 and one.tune.n_jobs == 1 and one.bound.n_jobs == 1
    assert one.tune.chunk < one.cluster.k  # several chunks, so two workers really run
    root = tmp_path_factory.mktemp("jobs2")
    folder = copy_folder(pipeline, root / "arts")
    cfg2 = variant(root / "jobs2.toml", {"elbow.n_jobs": 2, "tune.n_jobs": 2, "bound.n_jobs": 2})
    results = {stage: invoke(stage, "-c", cfg2, "--artifacts", folder) for stage in ("elbow", "bound", "tune")}
    return folder, results


@pytest.mark.parametrize("stage", ["elbow", "bound", "tune"])
def test_n_jobs_gives_identical_datasets(jobs2, pipeline, stage):
    folder, results = jobs2
    assert results[stage].exit_code == 0, results[stage].output
    a = read_artifact(folder / FILENAMES[stage], stage)
    assert json.loads(a.attrs["config_json"])[stage]["n_jobs"] == 2
    assert_same_datasets(folder / FILENAMES[stage], pipeline / FILENAMES[stage])


@pytest.mark.parametrize("stage", ["elbow", "bound", "tune"])
def test_n_jobs_gives_identical_content_hash(jobs2, pipeline, stage):
    folder, results = jobs2
    assert results[stage].exit_code == 0, results[stage].output
    a = read_artifact(folder / FILENAMES[stage], stage)
    b = read_artifact(pipeline / FILENAMES[stage], stage)
    assert a.content_sha256 == b.content_sha256


# --------------------------------------------------------------------------------------
# one aerogs process per artifacts folder
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [["tune"], ["run", "--force"], ["bound"]])
def test_locked_folder_is_refused_with_one_line(copy, command):
    before = snapshot(copy)
    with artifacts_lock(copy):
        res = invoke(*command, "-c", CERTIFIED, "--artifacts", copy)
    line = one_line(res)
    assert "in use" in line and str(copy) in line and f"pid {os.getpid()}" in line
    assert snapshot(copy) == before
    for stage in STAGES:
        read_artifact(copy / FILENAMES[stage], stage)
    # the lock is released: a command that takes it now runs (nothing to do here)
    res = invoke("run", "-c", CERTIFIED, "--artifacts", copy, "--until", "sample")
    assert res.exit_code == 0, res.output
    assert "nothing to do" in res.stdout


def test_second_tune_process_on_the_same_folder_exits_2(copy, tmp_path):
    cfg = slow_tune_config(tmp_path / "slow.toml")
    (copy / "gains.h5").unlink()
    cmd = [sys.executable, "-m", "aerogs_cli", "tune", "-c", str(cfg), "--artifacts", str(copy)]
    env = dict(os.environ, **ENV)
    with open(tmp_path / "first.out", "w") as out:
        first = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=tmp_path)
    try:
        # wait until the first process holds the lock (it writes its pid into the lock file)
        lock = copy / LOCK
        deadline = time.monotonic() + 300
        while not (lock.exists() and lock.read_text().split()[:1] == [str(first.pid)]):
            assert first.poll() is None, (tmp_path / "first.out").read_text()
            assert time.monotonic() < deadline, "first tune never took the lock"
            time.sleep(0.01)
        second = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path)
        assert first.poll() is None, "the first tune finished before the second one started; make it slower"
        assert second.returncode == 2, second.stdout + second.stderr
        assert second.stdout.strip() == ""
        lines = [ln for ln in second.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "in use" in lines[0] and f"pid {first.pid}" in lines[0], second.stderr
        assert "Traceback" not in second.stderr
        assert first.wait(timeout=600) == 0, (tmp_path / "first.out").read_text()
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    art = read_artifact(copy / "gains.h5", "tune")
    assert art.attrs["resumed_chunks"] == 0
    rows = {r.stage: r.state for r in status(load_config(cfg), copy)}
    assert rows["tune"] == "fresh"
    assert not list((copy / ".checkpoints").glob("tune-*"))


def test_library_users_get_the_stages_without_importing_them(pipeline, tmp_path):
    """A fresh interpreter that imports only aerogs_cli.pipeline (not the CLI, not
    aerogs_cli.stages) can ask for the status and run a stage."""
    code = (
        "import sys\n"
        "from aerogs_cli.core.config import load_config\n"
        "from aerogs_cli.pipeline import run_stage, status\n"
        f"cfg = load_config({str(CERTIFIED)!r})\n"
        f"rows = status(cfg, {str(pipeline)!r})\n"
        "assert [r.stage for r in rows] == ['sample', 'elbow', 'cluster', 'bound', 'tune', 'validate', 'simulate'], rows\n"
        "assert all(r.state == 'fresh' for r in rows), rows\n"
        "assert 'aerogs_cli.cli' not in sys.modules\n"
        f"run_stage('sample', cfg, {str(tmp_path)!r})\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "samples.h5").is_file()
