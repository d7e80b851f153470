"""Running stages: inputs, provenance, locking, staleness.

A stage is declared once (:class:`StageSpec`): the config sections it depends on, the
stages whose artifacts it reads, and a builder that turns the config and those
artifacts into datasets.  :func:`run_stage` executes one stage under the artifacts
folder's lock and writes its artifact atomically; :func:`status` compares what the
config declares now with what each artifact recorded when it was made (DVC-style:
content hashes, and the reason a stage is stale).
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

from .artifacts import FILENAMES, SCHEMA_VERSION, STAGES, Artifact, Dataset, read_artifact, write_artifact
from .config import Config, config_to_json, section_hash, toml_name
from .errors import CheckFailed, LockError
from .execution import Executor, LazyExecutor, LocalExecutor, open_executor, resolve_settings

__all__ = [
    "StageSpec",
    "StageOutput",
    "Context",
    "StageResult",
    "StageStatus",
    "REGISTRY",
    "register",
    "default_artifacts_dir",
    "run_stage",
    "status",
    "artifacts_lock",
]

ProgressFn = Callable[[str, int, int], None]


@dataclass
class StageOutput:
    """What a stage builder returns.

    Attributes
    ----------
    datasets : dict of str to Dataset
    attrs : dict
        The stage's own root attributes.
    seed : int
        The seed the stage used (-1 when it is deterministic).
    summary : list of (str, str)
        Rows for the command's printed summary.
    failures : list of str
        Failed design checks; the artifact is written, then :class:`CheckFailed` raised.
    figures : dict of str to callable
        ``file name -> function(path)`` drawing a figure from the written artifacts.
    after_write : callable, optional
        Called once the artifact is safely written (e.g. to drop checkpoints).
    volatile_attrs : tuple of str
        Attributes that differ between identical runs (timings, resume counts): stored
        but not hashed, so they never make downstream stages stale.
    """

    datasets: dict[str, Dataset]
    attrs: dict[str, Any]
    seed: int = -1
    summary: list[tuple[str, str]] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    figures: dict[str, Callable[[Path], None]] = field(default_factory=dict)
    after_write: Callable[[], None] | None = None
    volatile_attrs: tuple[str, ...] = ()


@dataclass
class Context:
    """What a builder gets: the config, the folder, progress, the executor of its
    parallel maps (:mod:`aerogs_cli.execution`), and its inputs."""

    cfg: Config
    artifacts_dir: Path
    config_hint: str = ""
    progress: ProgressFn | None = None
    loaded: dict[str, Artifact] = field(default_factory=dict)
    executor: Executor = field(default_factory=LocalExecutor)

    def input(self, stage: str) -> Artifact:
        """Read (once) the artifact of an upstream stage."""
        if stage not in self.loaded:
            path = self.artifacts_dir / FILENAMES[stage]
            self.loaded[stage] = read_artifact(path, stage, self.config_hint)
        return self.loaded[stage]

    def report(self, task: str, done: int, total: int) -> None:
        if self.progress is not None:
            self.progress(task, done, total)


@dataclass(frozen=True)
class StageSpec:
    """A declared stage.

    Attributes
    ----------
    sections : tuple of str
        Config sections (``"tune"``) or single values (``"bound.bias"``) the stage reads.
    ignore : tuple of str
        Dotted fields inside those sections that do not change the result (``n_jobs``).
    inputs : callable
        ``cfg -> tuple of upstream stage names`` whose artifacts the stage reads.
    """

    name: str
    sections: tuple[str, ...]
    inputs: Callable[[Config], tuple[str, ...]]
    build: Callable[[Context], StageOutput]
    description: str = ""
    ignore: tuple[str, ...] = ()


REGISTRY: dict[str, StageSpec] = {}


def register(spec: StageSpec) -> StageSpec:
    REGISTRY[spec.name] = spec
    return spec


@dataclass
class StageResult:
    stage: str
    path: Path
    output: StageOutput
    elapsed_s: float
    figures: list[Path]


def default_artifacts_dir(config_path: str | Path) -> Path:
    """``artifacts/<config file stem>/``, relative to the working directory."""
    return Path("artifacts") / Path(config_path).stem


@contextmanager
def artifacts_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on an artifacts folder, or refuse at once.

    Raises
    ------
    LockError
        Another process holds the lock.
    """
    folder.mkdir(parents=True, exist_ok=True)
    lock_path = folder / ".aerogs.lock"
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            raise LockError(
                f"{folder} is in use by another aerogs process (pid {holder}); wait for it or use another --artifacts folder"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        os.close(fd)


def stage_section_hashes(cfg: Config, spec: "StageSpec") -> dict[str, str]:
    """Hash of each config section or value a stage reads (its ``ignore`` fields left out)."""
    return {s: section_hash(cfg, (s,), spec.ignore) for s in spec.sections}


def _provenance(cfg: Config, spec: StageSpec, ctx: Context, seed: int, elapsed: float) -> dict:
    return {
        "config_json": config_to_json(cfg),
        "config_sha256": section_hash(cfg, tuple(Config.model_fields)),
        "stage_config_sha256": section_hash(cfg, spec.sections, spec.ignore),
        "sections": stage_section_hashes(cfg, spec),
        "inputs": [
            {
                "stage": name,
                "path": str(art.path),
                "content_sha256": art.content_sha256,
            }
            for name, art in sorted(ctx.loaded.items())
        ],
        "seed": seed,
        "elapsed_s": elapsed,
    }


def run_stage(
    stage: str,
    cfg: Config,
    artifacts_dir: str | Path,
    *,
    config_hint: str = "",
    progress: ProgressFn | None = None,
    lock: bool = True,
    executor: Executor | None = None,
) -> StageResult:
    """Run one stage and write its artifact (and figures).

    ``executor`` runs the stage's parallel maps (default: one opened from the config's
    ``[execution]`` section and the environment, closed after the stage); it never
    changes the artifact.

    Raises
    ------
    ArtifactError
        An input artifact is missing or unreadable.
    CheckFailed
        The artifact was written but a design check failed (the result is attached
        as ``exc.result``).
    """
    spec = REGISTRY[stage]
    folder = Path(artifacts_dir)
    held = artifacts_lock(folder) if lock else _null()
    if executor is None:
        settings = resolve_settings(cfg.execution)
        opened = LazyExecutor(lambda: open_executor(settings), settings.backend)
    with held, (_null(executor) if executor is not None else opened) as ex:
        ctx = Context(cfg=cfg, artifacts_dir=folder, config_hint=config_hint, progress=progress, executor=ex)
        t0 = time.perf_counter()
        for name in spec.inputs(cfg):
            ctx.input(name)
        out = spec.build(ctx)
        elapsed = time.perf_counter() - t0
        path = folder / FILENAMES[stage]
        prov = _provenance(cfg, spec, ctx, out.seed, elapsed)
        write_artifact(path, stage, out.datasets, out.attrs, prov, volatile_attrs=out.volatile_attrs)
        if out.after_write is not None:
            out.after_write()
        figures = []
        for fname, draw in out.figures.items():
            fpath = folder / fname
            draw(fpath)
            figures.append(fpath)
    result = StageResult(stage=stage, path=path, output=out, elapsed_s=elapsed, figures=figures)
    if out.failures:
        exc = CheckFailed(f"{stage}: " + "; ".join(out.failures))
        exc.result = result  # type: ignore[attr-defined]
        raise exc
    return result


@contextmanager
def _null(value: Any = None) -> Iterator[Any]:
    yield value


@dataclass(frozen=True)
class StageStatus:
    """Where one stage stands: ``missing``, ``fresh`` or ``stale``, and why."""

    stage: str
    state: str
    reasons: tuple[str, ...]
    path: Path


def status(cfg: Config, artifacts_dir: str | Path) -> list[StageStatus]:
    """Compare every registered stage's artifact with what the config declares now.

    A stage is stale when its config sections changed, an input's content changed (or
    its input is itself missing/stale and so will be remade), its schema is older, or it
    cannot be read.  Stages are reported in pipeline order.
    """
    folder = Path(artifacts_dir)
    out: list[StageStatus] = []
    current: dict[str, str | None] = {}  # stage -> content hash on disk (None if missing/unreadable)
    upstream_bad: dict[str, bool] = {}
    for stage in STAGES:
        if stage not in REGISTRY:
            continue
        spec = REGISTRY[stage]
        path = folder / FILENAMES[stage]
        reasons: list[str] = []
        try:
            import h5py

            if not path.exists():
                raise FileNotFoundError
            with h5py.File(path, "r") as f:
                attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        except FileNotFoundError:
            current[stage] = None
            upstream_bad[stage] = True
            out.append(StageStatus(stage, "missing", ("no artifact",), path))
            continue
        except (OSError, ValueError):
            current[stage] = None
            upstream_bad[stage] = True
            out.append(StageStatus(stage, "stale", ("artifact unreadable (truncated or corrupt)",), path))
            continue
        current[stage] = str(attrs.get("content_sha256", ""))
        if attrs.get("stage") != stage:
            reasons.append(f"file holds stage {attrs.get('stage')!r}")
        if attrs.get("schema_version") != SCHEMA_VERSION:
            reasons.append(f"schema version {attrs.get('schema_version')} (now {SCHEMA_VERSION})")
        recorded = json.loads(attrs.get("sections_json", "{}"))
        now = stage_section_hashes(cfg, spec)
        for sec in spec.sections:
            if recorded.get(sec) != now[sec]:
                reasons.append(f"config section [{toml_name(sec)}] changed" if "." not in sec else f"config value {toml_name(sec)} changed")
        rec_inputs = {d["stage"]: d["content_sha256"] for d in json.loads(attrs.get("inputs_json", "[]"))}
        for name in spec.inputs(cfg):
            if name not in rec_inputs:
                reasons.append(f"now also reads {FILENAMES[name]}")
            elif upstream_bad.get(name):
                reasons.append(f"input {FILENAMES[name]} will be remade")
            elif current.get(name) != rec_inputs[name]:
                reasons.append(f"input {FILENAMES[name]} changed")
        upstream_bad[stage] = bool(reasons)
        out.append(StageStatus(stage, "stale" if reasons else "fresh", tuple(reasons), path))
    return out
