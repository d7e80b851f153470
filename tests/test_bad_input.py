"""Bad input never crashes and never damages (issue 11, section 2).

Every row of the tables below was a traceback with exit 1 (PermissionError,
FileExistsError, NotADirectoryError, a zero-size array, a cKDTree ValueError,
OverflowError, "Unable to allocate 3.64 TiB", LinAlgError, UnicodeDecodeError), or a
silent acceptance (``sample.max_z_rate = inf``, now ``envelope.z_rate``, wrote ``samples.h5`` full of infinities and
exited 0; ``population = "24"`` was taken as 24), or a wrong message (``k_max = 100000``
ran 56 s, then named another field; a NaN hold value said "u must be finite").  Each
case must now exit 2 with exactly one line on stderr naming the field or the path,
print nothing on stdout, show no traceback, and leave every existing artifact exactly
as it was (bytes, mtime and inode).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import CERTIFIED, QUICK
from .helpers import ENV, copy_folder, invoke, snapshot, variant

INF, NAN = float("inf"), float("nan")
QUICK_SAMPLES = 1936  # 11^2 joint grid x 16 payloads (empty + 5 masses x 3 dimension sets), box velocity


def assert_refused(res, *fragments: str) -> str:
    """Exit 2, one line on stderr containing every fragment, nothing on stdout."""
    assert res.exit_code == 2, (res.exit_code, res.output)
    assert isinstance(res.exception, SystemExit), res.exception
    assert "Traceback" not in res.output
    assert res.stdout.strip() == "", res.stdout
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    line = lines[0]
    assert line.startswith("error: "), line
    for frag in fragments:
        assert frag in line, (frag, line)
    return line


# --------------------------------------------------------------------------------------
# config values: (dotted key, value, command, fragments of the one-line message)
# --------------------------------------------------------------------------------------

FIELDS = [
    # [model]: non-finite and unphysical numbers
    ("model.m_uav", INF, "run", ["model.m_uav", "finite"]),
    ("model.m_uav", NAN, "sample", ["model.m_uav", "finite"]),
    ("model.m_uav", 1e9, "run", ["model.m_uav", "less than or equal to 1000"]),
    ("model.g", INF, "run", ["model.g", "finite"]),
    ("model.g", 0.0, "run", ["model.g", "greater than 0"]),
    ("model.r0", [0.0, NAN, -0.1], "run", ["model.r0[1]", "finite"]),
    ("model.inertia_uav", [INF, 0.075, 0.12], "run", ["model.inertia_uav[0]", "finite"]),
    ("model.link1_length", INF, "run", ["model.link1_length", "finite"]),
    ("model.thrust_max", NAN, "simulate", ["model.thrust_max", "finite"]),
    ("model.joint_torque_max", "20", "simulate", ["model.joint_torque_max", "must be a number", "'20'"]),
    # [envelope] (the joint range and rates moved here from [sample])
    ("envelope.joint_high", INF, "sample", ["envelope.joint_high", "finite"]),
    ("envelope.joint_low", -10.0, "sample", ["envelope.joint_low", "greater than or equal to -3.14"]),
    ("envelope.z_rate", INF, "sample", ["envelope.z_rate", "finite"]),
    ("envelope.joint_rate", NAN, "run", ["envelope.joint_rate", "finite"]),
    ("envelope.body_rate", -1.0, "bound", ["envelope.body_rate", "greater than or equal to 0"]),
    ("envelope.attitude", 1.0, "validate", ["envelope.attitude", "less than or equal to 0.5"]),
    ("envelope.mass_max", INF, "bound", ["envelope.mass_max", "finite"]),
    ("envelope.empty_fraction", 1.0, "validate", ["envelope.empty_fraction", "less than 1"]),
    ("envelope.dims_high", [0.6, NAN, 0.08], "run", ["envelope.dims_high[1]", "finite"]),
    # the moved keys are refused in [sample], not silently ignored
    ("sample.joint_high", 1.0, "sample", ["sample.joint_high", "unknown key", "moved to [envelope] joint_high"]),
    ("sample.max_z_rate", 0.5, "sample", ["sample.max_z_rate", "unknown key", "moved to [envelope] z_rate"]),
    # [sample]
    ("sample.joint_grid", 7.5, "sample", ["sample.joint_grid", "whole number", "7.5"]),
    ("sample.joint_grid", "7", "sample", ["sample.joint_grid", "whole number", "'7'"]),
    ("sample.joint_points", 1, "sample", ["sample.joint_points", "greater than or equal to 2"]),
    # per-joint envelope, gains and references (any number of arm joints; the paper's are eps1, eps2)
    ("envelope.joints", {"eps1": {"low": 0.3, "high": -0.3}}, "sample", ["envelope", "joints.eps1", "low (0.3) must be below high (-0.3)"]),
    ("envelope.joints", {"eps1": {"low": 0.85}}, "sample", ["joints.eps1", "low (0.85) must be below high (0.8)"]),
    ("envelope.joints", {"eps2": {"rate": -1.0}}, "sample", ["envelope.joints.eps2.rate", "greater than or equal to 0"]),
    ("envelope.joints", {"eps1": {"high": INF}}, "sample", ["envelope.joints.eps1.high", "finite"]),
    ("envelope.joints", {"eps1": {"low": -4.0}}, "sample", ["envelope.joints.eps1.low", "greater than or equal to -3.14"]),
    ("envelope.joints", {"eps1": {"width": 0.3}}, "sample", ["envelope.joints.eps1.width", "unknown key"]),
    ("tune.gains", {"psi": {"kp": [3.0, 2.0]}}, "tune", ["tune.gains.psi", "kp: low must be below high"]),
    ("tune.gains", {"psi": {"kd": [0.0, 2.0]}}, "tune", ["tune.gains.psi.kd[0]", "greater than 0"]),
    ("scheduler.weights", [1.0] * 11, "bound", ["scheduler", "weights: 11 values"]),
    ("sample.velocity", "grid", "sample", ["sample.velocity", "'box'", "'vectors'"]),
    ("sample.masses", [0.0, INF], "sample", ["sample.masses[1]", "finite"]),
    ("sample.dimensions", [[0.1, NAN, 0.02]], "sample", ["sample.dimensions[0][1]", "finite"]),
    ("sample.n_velocities", True, "sample", ["sample.n_velocities", "whole number", "true"]),
    ("sample.seed", 2**40, "sample", ["sample.seed", "less than or equal to"]),
    # [elbow]
    ("elbow.k_max", 100000, "elbow", ["elbow.k_max", "100000", f"{QUICK_SAMPLES} samples"]),
    ("elbow.k_min", "4", "elbow", ["elbow.k_min", "whole number"]),
    ("elbow.n_jobs", 0, "elbow", ["elbow.n_jobs", "greater than or equal to 1"]),
    ("elbow.batch_size", 4096.0, "elbow", ["elbow.batch_size", "whole number"]),
    # [cluster]
    ("cluster.k", "twelve", "cluster", ["cluster.k", '"elbow"', "'twelve'"]),
    ("cluster.k", 100000, "cluster", ["cluster.k", f"{QUICK_SAMPLES} samples"]),
    ("cluster.k", 12.5, "cluster", ["cluster.k", "whole number"]),
    ("cluster.w_n", INF, "cluster", ["cluster.w_n", "finite"]),
    # [bound]
    ("bound.percentile", NAN, "bound", ["bound.percentile", "finite"]),
    ("bound.percentile", 0.0, "bound", ["bound.percentile", "greater than 0"]),
    ("bound.calibration_batch", 10**12, "bound", ["bound.calibration_batch", "less than or equal to"]),
    ("bound.n_jobs", 0, "bound", ["bound.n_jobs", "greater than or equal to 1"]),
    ("bound.n_jobs", 10**6, "bound", ["bound.n_jobs", "less than or equal to"]),
    ("bound.calibration_max", 99, "bound", ["bound.calibration_max", "greater than or equal to 100"]),
    ("bound.alpha", NAN, "bound", ["bound.alpha", "finite"]),
    ("bound.delta", 0.5, "bound", ["bound.delta", "less than 0.5"]),
    # [scheduler]
    ("scheduler.weights", [INF] + [1.0] * 11, "simulate", ["scheduler.weights[0]", "finite"]),
    ("scheduler.eps", 0.0, "simulate", ["scheduler.eps", "greater than 0"]),
    ("scheduler.k_neighbors", 100, "simulate", ["scheduler.k_neighbors", "24 clusters"]),
    # [tune]
    ("tune.kp_bounds", [10.0, INF], "tune", ["tune.kp_bounds[1]", "finite"]),
    ("tune.population", "24", "tune", ["tune.population", "whole number", "'24'"]),
    ("tune.population", 24.0, "tune", ["tune.population", "whole number"]),
    ("tune.generations", INF, "tune", ["tune.generations", "whole number"]),
    ("tune.a3", NAN, "tune", ["tune.a3", "finite"]),
    ("tune.w_max", INF, "tune", ["tune.w_max", "finite"]),
    ("tune.mutation_prob", 1.5, "tune", ["tune.mutation_prob", "less than or equal to 1"]),
    # [scenario]
    ("scenario.duration", INF, "simulate", ["scenario.duration", "finite"]),
    ("scenario.duration", NAN, "simulate", ["scenario.duration", "finite"]),
    ("scenario.duration", 1e9, "simulate", ["scenario.duration", "less than or equal to 86400"]),
    ("scenario.duration", 0.001, "simulate", ["scenario.duration", "shorter than two control periods"]),
    ("scenario.eps1", {"type": "sine", "amplitude": NAN}, "simulate", ["scenario.eps1.amplitude", "finite"]),
    ("scenario.eps1", {"type": "sine", "amplitude": 1.0, "frequency": INF}, "simulate",
     ["scenario.eps1.frequency", "finite"]),
    ("scenario.z", {"type": "hold", "value": NAN}, "simulate", ["scenario.z.value", "finite"]),
    ("scenario.eps2", {"type": "waypoints", "times": [0.0, INF], "values": [0.0, 1.0]}, "simulate",
     ["scenario.eps2.times[1]", "finite"]),
    ("scenario.payload", [{"t": 0.0, "mass": INF, "dims": [0.1, 0.02, 0.02]}], "simulate",
     ["scenario.payload[0].mass", "finite"]),
    ("scenario.payload", [{"t": 0.0, "mass": 0.5, "dims": [0.1, NAN, 0.02]}], "simulate",
     ["scenario.payload[0].dims[1]", "finite"]),
    # [simulate]
    ("simulate.disturbance", [NAN, 0.0, 0.0, 0.0, 0.0, 0.0], "simulate", ["simulate.disturbance[0]", "finite"]),
    ("simulate.plant_rate", INF, "simulate", ["simulate.plant_rate", "finite"]),
    ("simulate.control_rate", 0.0, "simulate", ["simulate.control_rate", "greater than 0"]),
    ("simulate.noise_q", NAN, "simulate", ["simulate.noise_q", "finite"]),
    ("simulate.delay_steps", 1.5, "simulate", ["simulate.delay_steps", "whole number"]),
    ("simulate.saturation", "yes", "simulate", ["simulate.saturation", "true or false"]),
    # [validate] (the TOML table's name, not the attribute's)
    ("validate.mc_duration", INF, "validate", ["validate.mc_duration", "finite"]),
    ("validate.mc_duration", 0.001, "validate", ["validate.mc_duration", "shorter than two control periods"]),
    ("validate.mc_scenarios", "4", "validate", ["validate.mc_scenarios", "whole number"]),
    ("validate.envelope_samples", 0, "validate", ["validate.envelope_samples", "greater than or equal to 1"]),
    ("validate.envelope_samples", 10**7, "validate", ["validate.envelope_samples", "less than or equal to"]),
    ("validate.min_envelope_coverage", NAN, "validate", ["validate.min_envelope_coverage", "finite"]),
    ("validate.min_mu_coverage", 1.5, "validate", ["validate.min_mu_coverage", "less than or equal to 1"]),
    ("validate.max_joint_error", NAN, "validate", ["validate.max_joint_error", "finite"]),
    # [execution]: as strict as every other section (``"yes"`` loaded as true, ``"2"`` as 2)
    ("execution.allow_insecure", "yes", "run", ["execution.allow_insecure", "true or false", "'yes'"]),
    ("execution.allow_insecure", 1, "tune", ["execution.allow_insecure", "true or false"]),
    ("execution.dask_workers", "2", "run", ["execution.dask_workers", "whole number", "'2'"]),
    ("execution.n_jobs", 2.0, "tune", ["execution.n_jobs", "whole number"]),
    ("execution.threads_per_worker", True, "validate", ["execution.threads_per_worker", "whole number", "true"]),
    ("execution.connect_timeout", "20", "run", ["execution.connect_timeout", "must be a number", "'20'"]),
    ("execution.connect_timeout", INF, "run", ["execution.connect_timeout", "finite"]),
    ("execution.address", 8786, "run", ["execution.address", "string", "8786"]),
    ("execution.tls_cert", ["a.pem"], "run", ["execution.tls_cert", "string"]),
]  # fmt: skip
FIELD_IDS = [f"{k}={v!r}"[:60] for k, v, *_ in FIELDS]


def _toml_value(v) -> str:
    # the helpers' emitter writes repr(inf) = "inf", which is TOML
    if isinstance(v, float) and v != v:
        return "nan"
    if isinstance(v, float) and v in (INF, -INF):
        return "inf" if v > 0 else "-inf"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def bad_config(path: Path, key: str, value, base: Path = QUICK) -> Path:
    """The quick config (or ``base``) with one value replaced (written by hand: inf and nan are TOML)."""
    section, name = key.split(".", 1)
    text = base.read_text()
    import tomllib

    data = tomllib.loads(text)
    data.setdefault(section, {})[name] = value
    lines = []
    for sec, body in data.items():
        lines.append(f"[{sec}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
        lines.append("")
    path.write_text("\n".join(lines))
    return path


@pytest.mark.parametrize("key,value,command,fragments", FIELDS, ids=FIELD_IDS)
def test_bad_value_exits_2_with_one_line_and_touches_nothing(copy, tmp_path, key, value, command, fragments):
    cfg = bad_config(tmp_path / "bad.toml", key, value)
    before = snapshot(copy, with_stat=True)
    line = assert_refused(invoke(command, "-c", cfg, "--artifacts", copy), *fragments)
    assert str(cfg) in line
    assert snapshot(copy, with_stat=True) == before


# values valid on their own that do not fit the airframe (its joints, its n): refused when
# the stage binds the config to the airframe, with the same one line, before any write (on
# the config of the session's folder, so that the stage's inputs are fresh)
# --------------------------------------------------------------------------------------

AIRFRAME_FIELDS = [
    ("envelope.joints", {"elbow": {"low": -0.1}}, "sample", ["envelope.joints.elbow", "not an arm joint", "eps1, eps2"]),
    ("tune.gains", {"yaw": {"kp": [1.0, 2.0]}}, "tune", ["tune.gains.yaw", "not a coordinate", "z, phi, theta, psi, eps1, eps2"]),
    ("scenario.joints", {"elbow": {"type": "hold"}}, "simulate", ["scenario.joints.elbow", "not an arm joint", "eps1, eps2"]),
    ("scheduler.weights", [1.0, 2.0] + [1.0] * 12, "bound", ["scheduler.weights", "14 weights", "12 variables"]),
]  # fmt: skip


@pytest.mark.parametrize("key,value,command,fragments", AIRFRAME_FIELDS, ids=[f"{k}={v!r}"[:60] for k, v, *_ in AIRFRAME_FIELDS])
def test_value_that_does_not_fit_the_airframe_exits_2_and_touches_nothing(copy, tmp_path, key, value, command, fragments):
    cfg = bad_config(tmp_path / "bad.toml", key, value, base=CERTIFIED)
    before = snapshot(copy, with_stat=True)
    assert_refused(invoke(command, "-c", cfg, "--artifacts", copy), *fragments)
    assert snapshot(copy, with_stat=True) == before


# --------------------------------------------------------------------------------------
# config files that are not TOML text
# --------------------------------------------------------------------------------------

FILES = [
    ("not-utf8", b"[model]\nm_uav = 4.5  # \xff\xfe caf\xe9\n", ["not UTF-8", "line 2"]),
    ("latin-1", "[scenario]\nduration = 3.0\n# Düsseldorf\n".encode("latin-1"), ["not UTF-8", "line 3"]),
    ("not-toml", b"[sample\njoint_grid = 3\n", ["not valid TOML"]),
    ("unknown-section", b"[modle]\nm_uav = 4.5\n", ["modle: unknown section"]),
    ("misspelt-key", b"[tune]\npopulaton = 24\n", ["tune.populaton: unknown key", "did you mean population"]),
    ("top-level-key", b"duration = 3.0\n", ["duration: unknown section"]),
]  # fmt: skip


@pytest.mark.parametrize("name,data,fragments", FILES, ids=[f[0] for f in FILES])
def test_unreadable_config_text_exits_2(copy, tmp_path, name, data, fragments):
    cfg = tmp_path / f"{name}.toml"
    cfg.write_bytes(data)
    before = snapshot(copy, with_stat=True)
    assert_refused(invoke("run", "-c", cfg, "--artifacts", copy), str(cfg), *fragments)
    assert snapshot(copy, with_stat=True) == before


def test_config_that_is_a_folder_exits_2(copy, tmp_path):
    before = snapshot(copy, with_stat=True)
    assert_refused(invoke("run", "-c", tmp_path, "--artifacts", copy), "cannot read config", str(tmp_path))
    assert snapshot(copy, with_stat=True) == before


# --------------------------------------------------------------------------------------
# resource limits: valid field by field, refused before any work
# --------------------------------------------------------------------------------------

LIMITS = [
    # "Unable to allocate 3.64 TiB": a day-long run at a MHz plant rate
    ({"scenario.duration": 86400.0, "simulate.plant_rate": 1e6, "simulate.control_rate": 1e5}, "simulate",
     ["simulate", "plant steps", "scenario.duration x simulate.plant_rate"]),
    ({"scenario.duration": 86400.0, "simulate.plant_rate": 1e6, "simulate.control_rate": 1e5}, "run",
     ["simulate", "plant steps"]),
    ({"validate.mc_scenarios": 100000, "validate.mc_duration": 86400.0}, "validate",
     ["validate", "plant steps", "validate.mc_scenarios"]),
    # at their largest valid values, 5e6 test (or calibration) states need about 15 GiB
    ({"validate.envelope_samples": 5_000_000}, "validate", ["validate would need about", "GiB of memory"]),
    ({"bound.calibration_batch": 5_000_000, "bound.calibration_max": 50_000_000}, "bound",
     ["bound would need about", "GiB of memory", "bound.calibration_batch"]),
    ({"sample.joint_grid": 1000, "sample.velocity": "vectors", "sample.n_velocities": 1000}, "sample",
     ["sample would need about", "memory"]),
    ({"sample.joint_grid": 400, "elbow.k_max": 2000}, "elbow", ["elbow", "samples x elbow.k_max"]),
    ({"tune.population": 100000, "tune.elite": 2}, "tune", ["tune would need about", "tune.population"]),
]  # fmt: skip


@pytest.mark.parametrize("changes,command,fragments", LIMITS, ids=[f"limit{i}-{c}" for i, (_, c, _) in enumerate(LIMITS)])
def test_resource_limit_is_checked_before_work(copy, tmp_path, monkeypatch, changes, command, fragments):
    # the memory budget is half this machine's memory: pin it (to the fallback, 8 GiB) so
    # that the rows refuse on any machine
    monkeypatch.setattr("aerogs_cli.core.limits.memory_budget", lambda: 8 * 2.0**30)
    cfg = variant(tmp_path / "big.toml", changes)
    before = snapshot(copy, with_stat=True)
    assert_refused(invoke(command, "-c", cfg, "--artifacts", copy), *fragments)
    assert snapshot(copy, with_stat=True) == before


# --------------------------------------------------------------------------------------
# artifacts folders that cannot be written: one line naming the path
# --------------------------------------------------------------------------------------


def test_artifacts_folder_that_is_a_file_exits_2(tmp_path):
    f = tmp_path / "a-file"
    f.write_text("keep me")
    assert_refused(invoke("sample", "-c", QUICK, "--artifacts", f), str(f), "exists and is not a folder")
    assert f.read_text() == "keep me"


@pytest.mark.parametrize("command", ["run", "sample", "tune"])
def test_artifacts_folder_under_a_file_exits_2(tmp_path, command):
    f = tmp_path / "a-file"
    f.write_text("keep me")
    assert_refused(invoke(command, "-c", QUICK, "--artifacts", f / "sub"), str(f / "sub"), "is a file, not a folder")
    assert f.read_text() == "keep me"


@pytest.fixture
def immutable(copy):
    """The quick pipeline copy, made immutable (chattr +i; root cannot write it either)."""
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(copy)]).returncode != 0:
        pytest.skip("chattr +i is not available here")
    try:
        yield copy
    finally:
        subprocess.run(["chattr", "-i", str(copy)], check=True)


@pytest.mark.parametrize("command", ["run", "tune", "simulate"])
def test_immutable_artifacts_folder_exits_2_before_work(immutable, command, tmp_path):
    cfg = variant(tmp_path / "other-gens.toml", {"tune.generations": 3})  # tune and later stale
    before = snapshot(immutable, with_stat=True)
    res = invoke(command, "-c", cfg, "--artifacts", immutable, *(["--allow-stale"] if command == "simulate" else []))
    assert_refused(res, str(immutable), "not permitted")
    assert snapshot(immutable, with_stat=True) == before


def test_immutable_artifact_file_exits_2_naming_it(copy, tmp_path):
    target = copy / "gains.h5"
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(target)]).returncode != 0:
        pytest.skip("chattr +i is not available here")
    try:
        cfg = variant(tmp_path / "other-gens.toml", {"tune.generations": 3})
        before = snapshot(copy, with_stat=True)
        assert_refused(invoke("tune", "-c", cfg, "--artifacts", copy), "gains.h5", "not permitted")
        after = snapshot(copy, with_stat=True)
        assert after["gains.h5"] == before["gains.h5"]
        assert {k for k in after if not k.startswith(".")} == {k for k in before if not k.startswith(".")}
    finally:
        subprocess.run(["chattr", "-i", str(target)], check=True)


def _cli_without_override(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``python -m aerogs_cli ARGS`` subject to file modes (root's override capabilities dropped)."""
    prefix = []
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv: file modes cannot be enforced")
        prefix = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--inh-caps=-all"]
    return subprocess.run([*prefix, sys.executable, "-m", "aerogs_cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=dict(os.environ, **ENV), timeout=120)  # fmt: skip


@pytest.mark.parametrize("command", ["run", "sample"])
def test_read_only_artifacts_folder_exits_2(pipeline, tmp_path, command):
    root = tmp_path
    try:
        arts = copy_folder(pipeline, root / "arts")
        cfg = root / "quick.toml"
        cfg.write_text(QUICK.read_text())
        for p in [arts, *arts.rglob("*")]:
            os.chmod(p, 0o555 if p.is_dir() else 0o444)
        before = snapshot(arts, with_stat=True)
        res = _cli_without_override([command, "-c", str(cfg), "--artifacts", str(arts), "--force"] if command == "run"
                                   else [command, "-c", str(cfg), "--artifacts", str(arts)], root)  # fmt: skip
        assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
        assert "Traceback" not in res.stderr
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and str(arts) in lines[0] and "permission denied" in lines[0], res.stderr
        assert snapshot(arts, with_stat=True) == before
    finally:
        for p in root.rglob("*"):
            if p.is_dir():
                os.chmod(p, 0o755)


# --------------------------------------------------------------------------------------
# what a newcomer types (issue 17, section 4): huge values, a folder given to inspect,
# a busy mission folder
# --------------------------------------------------------------------------------------

HUGE = 100_000
LONG_VALUES = [
    ("tune.population", "x" * HUGE, "tune", "tune.population"),
    ("sample.velocity", "y" * HUGE, "sample", "sample.velocity"),
    ("cluster.k", "e" * HUGE, "cluster", "cluster.k"),
    ("model.m_uav", "1" * HUGE, "sample", "model.m_uav"),
    ("scenario.eps1", {"type": "z" * HUGE}, "simulate", "scenario.eps1"),
    ("tune." + "k" * HUGE, 1, "tune", "tune.kkkk"),  # an unknown key of 100,000 characters
]  # fmt: skip


@pytest.mark.parametrize("key,value,command,field", LONG_VALUES, ids=[f"{k[:20]}={str(v)[:8]}" for k, v, *_ in LONG_VALUES])
def test_a_huge_value_is_cut_in_the_error_line(copy, tmp_path, key, value, command, field):
    """Before: a 100,000-character value was echoed whole (a 100 kB error line)."""
    cfg = bad_config(tmp_path / "bad.toml", key, value)
    line = assert_refused(invoke(command, "-c", cfg, "--artifacts", copy), str(cfg), field, "characters)")
    assert len(line) < 400 + len(str(cfg)), len(line)
    import re

    counts = [int(n.replace(",", "")) for n in re.findall(r"\(([\d,]+) characters\)", line)]
    assert counts and HUGE <= counts[0] <= HUGE + 10, line  # the value's length (with its quotes or key)


def test_a_huge_command_line_value_is_cut_too(copy):
    line = assert_refused(invoke("simulate", "-c", CERTIFIED, "--artifacts", copy, "--controller", "c" * HUGE), "characters)")
    assert len(line) < 1000, len(line)


def test_inspect_on_a_design_folder_lists_its_artifacts(pipeline):
    """Before: "<folder> is truncated or corrupt (not a readable HDF5 file)"."""
    line = assert_refused(invoke("inspect", pipeline), f"{pipeline} is a folder, not an artifact", "samples.h5",
                          "gains.h5", "validation.h5", f"aerogs inspect {pipeline / 'samples.h5'}", "aerogs status")  # fmt: skip
    assert "corrupt" not in line


def test_inspect_on_an_empty_folder_says_so(tmp_path):
    line = assert_refused(invoke("inspect", tmp_path), f"{tmp_path} is a folder with no artifacts")
    assert "corrupt" not in line


def test_inspect_on_a_file_that_is_not_hdf5_still_says_corrupt(tmp_path):
    f = tmp_path / "notes.h5"
    f.write_text("not hdf5")
    assert_refused(invoke("inspect", f), str(f), "truncated or corrupt")


def test_a_busy_mission_folder_names_the_option_that_chose_it(pipeline, tmp_path):
    """Before: "... use another --artifacts folder", where a mission's folder is --out."""
    from aerogs_cli.pipeline import artifacts_lock

    mission = tmp_path / "m.toml"
    mission.write_text('[scenario]\nduration = 1.0\npayload = [{ t = 0.0, mass = 0.1, dims = [0.1, 0.02, 0.02] }]\n')
    out = tmp_path / "out"
    with artifacts_lock(out):  # another process flying into the same folder
        line = assert_refused(invoke("simulate", "--design", pipeline, "-c", mission, "--out", out), "in use", "--out")
    assert "--artifacts" not in line


# --------------------------------------------------------------------------------------
# execution settings: checked before the first stage runs (nothing is created)
# --------------------------------------------------------------------------------------

DASK_MISSING = "error: execution.backend = \"dask\" needs the dask extra (distributed is not installed): pip install 'aerogs[dask]'"

# (config changes, extra options, hide distributed, the exact line or its fragments)
EXECUTION = [
    # was an internal error (exit 3) after sample, at the first parallel map
    ({"execution.backend": "dask"}, [], True, DASK_MISSING),
    ({"execution.backend": "dask", "execution.address": "tls://sched.example:8786"}, [], True, DASK_MISSING),
    ({}, ["--backend", "dask"], True, DASK_MISSING),
    ({}, ["--scheduler", "tcp://127.0.0.1:8786"], True, DASK_MISSING),
    # scheduler addresses and TLS files: refused before sample, not at the first map
    ({"execution.backend": "dask", "execution.address": "tls://sched.example:8786"}, [], False,
     ["tls://sched.example:8786 needs mutual TLS", "execution.tls_ca_file and execution.tls_cert"]),
    ({"execution.backend": "dask", "execution.address": "tls://sched.example:8786",
      "execution.tls_ca_file": "/nonexistent/ca.pem", "execution.tls_cert": "/nonexistent/me.pem"}, [], False,
     ["TLS ca file file not found: /nonexistent/ca.pem"]),
    ({"execution.backend": "dask", "execution.address": "tcp://10.1.2.3:8786"}, [], False,
     ["refusing plain tcp:// to 10.1.2.3", "execution.allow_insecure"]),
    ({}, ["--scheduler", "udp://127.0.0.1:8786"], False, ["scheduler address 'udp://127.0.0.1:8786'", "tcp://host:port"]),
]  # fmt: skip


@pytest.mark.parametrize("changes,options,hide,expected", EXECUTION, ids=[f"execution{i}" for i in range(len(EXECUTION))])
def test_execution_settings_are_refused_before_the_first_stage(tmp_path, monkeypatch, changes, options, hide, expected):
    if hide:
        monkeypatch.setitem(sys.modules, "distributed", None)  # as if the dask extra were not installed
    cfg = variant(tmp_path / "exec.toml", changes)
    folder = tmp_path / "arts"
    res = invoke("run", "-c", cfg, "--artifacts", folder, *options)
    if isinstance(expected, str):
        line = assert_refused(res)
        assert line == expected
    else:
        assert_refused(res, *expected)
    assert not folder.exists()  # not even sample ran


def test_dask_backend_without_distributed_in_a_fresh_process(tmp_path):
    """The module hidden in a real interpreter (no test process state): one line, exit 2."""
    cfg = variant(tmp_path / "dask.toml", {"execution.backend": "dask"})
    code = ("import sys; sys.modules['distributed'] = None; sys.argv = ['aerogs'] + sys.argv[1:]; "
            "from aerogs_cli.cli import main; main()")  # fmt: skip
    folder = tmp_path / "arts"
    proc = subprocess.run([sys.executable, "-c", code, "run", "-c", str(cfg), "--artifacts", str(folder)],
                          capture_output=True, text=True, env=dict(os.environ, **ENV), cwd=tmp_path, timeout=120)  # fmt: skip
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert proc.stdout == ""
    assert proc.stderr.strip() == DASK_MISSING
    assert not folder.exists()
