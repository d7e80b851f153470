"""Helpers shared by the pipeline and fault tests: CLI invocation, config variants,
folder snapshots, and one quick pipeline run per test session."""

from __future__ import annotations

import json
import re
import shutil
import tomllib
from pathlib import Path

import h5py
import numpy as np
from typer.testing import CliRunner

from aerogs_cli.artifacts import FILENAMES, STAGES
from aerogs_cli.cli import app

from .conftest import CERTIFIED

# a wide terminal, so that rich neither folds tables nor wraps the one-line errors
ENV = {"COLUMNS": "400", "TERM": "xterm"}
PNG = b"\x89PNG\r\n\x1a\n"
ARTIFACTS = tuple(FILENAMES[s] for s in STAGES)
FIGURES = ("elbow.png", "uncertainty.png", "beta.png", "validation.png", "tracking.png", "clusters.png", "rmse.png")
ALL = frozenset(STAGES)
LOCK = ".aerogs.lock"


# --------------------------------------------------------------------------------------
# helpers (also imported by test_faults)
# --------------------------------------------------------------------------------------


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], env=ENV)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def dump_toml(data: dict) -> str:
    """TOML text of ``{section: {key: value}}`` (nested tables written inline)."""
    out = []
    for section, body in data.items():
        out.append(f"[{section}]")
        out += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
        out.append("")
    return "\n".join(out)


def variant(path: Path, changes: dict, base: Path = CERTIFIED) -> Path:
    """Write ``base`` with dotted ``section.key`` values replaced to ``path``."""
    data = tomllib.loads(base.read_text())
    for dotted, value in changes.items():
        node = data
        *parents, key = dotted.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[key] = value
    path.write_text(dump_toml(data))
    return path


def slow_tune_config(path: Path) -> Path:
    """The certified (quick) config with a tune of 6 chunks of 2 clusters, each taking a while."""
    return variant(path, {"tune.chunk": 2, "tune.n_jobs": 1, "tune.population": 24, "tune.generations": 40})


def copy_folder(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(LOCK))
    return dst


def snapshot(folder: Path, with_stat: bool = False) -> dict:
    """Every file under ``folder`` (but the lock file): bytes, and (mtime, inode) if asked."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != LOCK:
            st = p.stat()
            out[str(p.relative_to(folder))] = (p.read_bytes(), st.st_mtime_ns, st.st_ino) if with_stat else p.read_bytes()
    return out


def datasets_of(path: Path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return out


def assert_same_datasets(a: Path, b: Path):
    da, db = datasets_of(a), datasets_of(b)
    assert set(da) == set(db), (a, b)
    for name in da:
        assert da[name].dtype == db[name].dtype, name
        assert np.array_equal(da[name], db[name], equal_nan=da[name].dtype.kind == "f"), f"{a.name}:{name}"


def one_line(res) -> str:
    """The single non-empty output line of a failed command (exit 2, no traceback)."""
    assert res.exit_code == 2, res.output
    assert isinstance(res.exception, SystemExit), res.exception
    assert "Traceback" not in res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1, res.output
    return lines[0]


def stage_lines(stdout: str) -> list[tuple[str, str]]:
    """The ``<stage>: <why>`` lines ``aerogs run`` prints before running each stage."""
    return re.findall(rf"^({'|'.join(STAGES)}): (.*)$", stdout, flags=re.M)


_SHARED: dict = {}


def quick_pipeline(tmp_path_factory) -> tuple[Path, object]:
    """One ``aerogs run -c tests/certified.toml`` per test session: (folder, CliRunner result)."""
    if "quick" not in _SHARED:
        folder = tmp_path_factory.mktemp("pipeline-quick")
        _SHARED["quick"] = (folder, invoke("run", "-c", CERTIFIED, "--artifacts", folder))
    return _SHARED["quick"]


def quick_pipeline_folder(tmp_path_factory) -> Path:
    """sample .. simulate of the certified config once per session, in a fixed folder under
    the session's base temp dir (test_tuning and test_simulation share it); check failures kept."""
    from aerogs_cli.core.config import load_config
    from aerogs_cli.core.errors import CheckFailed

    folder = tmp_path_factory.getbasetemp() / "aerogs-quick-pipeline"
    done = folder / "DONE"
    if done.exists():
        return folder
    import aerogs_cli.stages  # noqa: F401  (registers the stages)
    from aerogs_cli.pipeline import run_stage

    cfg = load_config(CERTIFIED)
    if folder.exists():
        shutil.rmtree(folder)
    stages = ["sample"] + (["elbow"] if cfg.cluster.k == "elbow" else []) + ["cluster", "bound", "tune", "simulate"]
    for stage in stages:
        try:
            run_stage(stage, cfg, folder)
        except CheckFailed:
            pass  # the artifact is written; the tests below check the certificates themselves
    done.write_text("ok")
    return folder
