"""Running one stage: inputs checked, builder run under the folder's lock, artifact and
figures written atomically, with provenance (the config it read, its inputs' hashes)."""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from ..artifacts import write_artifact
from ..core.config import Config, config_to_json, section_hash
from ..core.errors import (ArtifactError, CheckFailed, InputError, StaleInputError, StorageError, UndeclaredOutput,
                           os_error_message)
from ..execution import Executor, LazyExecutor, check_settings, open_executor, resolve_settings
from ..execution.workers import workers_exit_with_parent
from .contract import config_view
from .lock import _check_replaceable, _note_lock, artifacts_lock
from .outputs import _read_record, _write_outputs
from .spec import Context, ProgressFn, StageOutput, StageSpec, registry, stage_section_hashes
from .status import status

__all__ = ["StageResult", "run_stage", "engine_stages", "check_engine"]


@dataclass
class StageResult:
    """One stage's run: its artifact, output, time, figures, and ``config_reads``, the
    declared config paths its builder read (figures included)."""

    stage: str
    path: Path
    output: StageOutput
    elapsed_s: float
    figures: list[Path]
    config_reads: frozenset[str] = frozenset()


def _provenance(cfg: Config, spec: StageSpec, ctx: Context, seed: int, elapsed: float, declared: Config,
                config_path: str = "") -> dict:  # fmt: skip
    # the sections' hashes are those of the declared config (the file), so that a
    # command-line option (--compare, --controller) does not make the result stale;
    # config_json is the config the stage actually ran with
    return {
        "config_json": config_to_json(cfg),
        "config_path": config_path,
        "config_sha256": section_hash(cfg, tuple(Config.model_fields)),
        "stage_config_sha256": section_hash(declared, spec.sections, spec.ignore),
        "sections": stage_section_hashes(declared, spec),
        "inputs": [
            {
                "stage": name,
                "path": str(art.path),
                "content_sha256": art.content_sha256,
            }
            for name, art in sorted(ctx.loaded.items())
        ],
        "config_reads": sorted(ctx.reads),
        "seed": seed,
        "elapsed_s": elapsed,
    }


def engine_stages(stages) -> tuple[str, ...]:
    """The stages of ``stages`` that fly on ``[simulate] engine`` (they declare it)."""
    reg = registry()
    return tuple(s for s in stages if any(sec in ("simulate", "simulate.engine") for sec in reg[s].sections))


def check_engine(cfg: Config, stages) -> None:
    """Before any work: the compiled engine can be had when one of ``stages`` flies on it
    (a C compiler, or its library already in the cache).

    The compiled engine is never swapped for the Python one behind the user's back (their
    results agree to rounding, not bit for bit, and validation.h5 records the engine):
    without it the stage is refused, naming the remedy.

    Raises
    ------
    CompilerError
    InputError
        The airframe has no arm joint (the C law's coordinates end with at least one).
    """
    if cfg.simulate.engine != "compiled" or not engine_stages(stages):
        return
    from ..airframe import airframe
    from ..flight.build import load_runtime

    m = airframe(cfg).n_joints
    if m < 1:  # (a space-filling design of 3+ joints has a C lookup: the joint points as one factor)
        raise InputError("simulate.engine = \"compiled\": the C law needs at least one arm joint; this airframe has"
                         " none: set [simulate] engine = \"python\"")  # fmt: skip

    load_runtime("double")


def run_stage(
    stage: str,
    cfg: Config,
    artifacts_dir: str | Path,
    *,
    config_hint: str = "",
    progress: ProgressFn | None = None,
    lock: bool = True,
    declared: Config | None = None,
    allow_stale: bool = False,
    inputs_dir: str | Path | None = None,
    on_warning: Callable[[str], None] | None = None,
    executor: Executor | None = None,
    config_path: str | Path | None = None,
    folder_option: str = "--artifacts",
) -> StageResult:
    """Run one stage and write its artifact (and figures).

    Parameters
    ----------
    stage : str
    cfg : Config
        The config the stage runs with (the file's, with command-line options applied).
    artifacts_dir : path-like
        Where the artifact and its figures are written.
    declared : Config, optional
        The config as declared in the file, before command-line options; staleness is
        judged against it (default ``cfg``).
    allow_stale : bool
        Run even when an input artifact is stale with respect to ``declared``.
    inputs_dir : path-like, optional
        Read the inputs from this folder instead (a mission flown on a finished design);
        the staleness check is then the caller's.
    on_warning : callable, optional
        Called with each warning as the stage raises it (they end in ``output.warnings`` too).
    executor : Executor, optional
        Runs the stage's parallel maps (default: one opened from the config's
        ``[execution]`` section and the environment, closed after the stage); it never
        changes the artifact.
    config_path : path-like, optional
        The file ``cfg`` was read from, recorded (absolute, not hashed) so that a hint
        about this design can name it; the stage's reports name it too.
    folder_option : str
        The command-line option that named ``artifacts_dir`` (``--out`` for a mission), for messages.

    Raises
    ------
    ResourceLimitError
        The config asks for more work or memory than the limits allow (nothing is read).
    StaleInputError
        An input is stale and ``allow_stale`` is false.
    ArtifactError
        An input artifact is missing or unreadable.
    StorageError
        The artifact or a figure cannot be written.
    CheckFailed
        The artifact was written but a design check failed (the result is attached
        as ``exc.result``).
    """
    from ..core.limits import check_resources

    spec = registry()[stage]
    folder = Path(artifacts_dir)
    declared = declared if declared is not None else cfg
    check_resources(cfg, (stage,))
    check_engine(cfg, (stage,))
    src = Path(inputs_dir) if inputs_dir is not None else None
    held = artifacts_lock(folder, folder_option) if lock else _null()
    if executor is None:
        settings = resolve_settings(cfg.execution)
        check_settings(settings)
        opened = LazyExecutor(lambda: open_executor(settings), settings.backend)
    with held, (_null(executor) if executor is not None else opened) as ex:
        reads: set[str] = set()
        view = config_view(cfg, stage, spec.sections, spec.ignore, reads)
        ctx = Context(cfg=view, artifacts_dir=folder, config_hint=config_hint, progress=progress, executor=ex,
                      config_path=str(config_path) if config_path is not None else "",
                      config_sha256=section_hash(cfg, tuple(Config.model_fields)), inputs_dir=src, on_warning=on_warning, stage=stage, inputs=spec.inputs_for(cfg),
                      peeks=spec.peeks, reads=reads)  # fmt: skip
        _note_lock(folder, stage)
        rec = _read_record(folder, stage) or {}
        previous = rec.get("files", {}) if isinstance(rec.get("files"), dict) else {}
        _check_replaceable([folder / spec.filename, *(folder / n for n in (*spec.outputs, *previous))])
        t0 = time.perf_counter()
        for name in ctx.inputs:
            ctx.input(name)  # a missing or damaged input is refused here, naming the file
        if src is None and not allow_stale:
            _refuse_stale_inputs(stage, declared, folder, config_hint)
        with workers_exit_with_parent():
            out = spec.build(ctx)
        stray = sorted(set(out.figures) - set(spec.outputs))
        if stray:
            raise UndeclaredOutput(f"stage {stage!r} writes {', '.join(stray)}, which it does not declare (outputs)", stage)
        out.warnings = ctx.warnings + [w for w in out.warnings if w not in ctx.warnings]
        elapsed = time.perf_counter() - t0
        path = folder / spec.filename
        prov = _provenance(cfg, spec, ctx, out.seed, elapsed, declared,
                           os.path.abspath(config_path) if config_path is not None else "")  # fmt: skip
        try:
            content = write_artifact(path, stage, out.datasets, out.attrs, prov, volatile_attrs=out.volatile_attrs)
            if out.after_write is not None:
                out.after_write()
            figures = _write_outputs(folder, stage, spec, out, content)
        except OSError as exc:
            raise StorageError(os_error_message(exc, "write", getattr(exc, "filename", None) or folder)) from None
    result = StageResult(stage=stage, path=path, output=out, elapsed_s=elapsed, figures=figures,
                         config_reads=frozenset(ctx.reads))  # fmt: skip
    if out.failures:
        exc = CheckFailed(f"{stage}: " + "; ".join(out.failures))
        exc.result = result  # type: ignore[attr-defined]
        raise exc
    return result


def _refuse_stale_inputs(stage: str, declared: Config, folder: Path, config_hint: str) -> None:
    """Raise :class:`StaleInputError` when an input of ``stage`` is stale (not when missing:
    reading it then says so)."""
    from ..artifacts.store import PLACEHOLDER_CONFIG

    config_hint = config_hint or f" -c {PLACEHOLDER_CONFIG} --artifacts {folder}"
    wanted = set(registry()[stage].inputs_for(declared))
    for row in status(declared, folder):
        if row.stage in wanted and row.state == "stale":
            raise StaleInputError(
                f"input {row.path} is stale ({'; '.join(row.reasons)}): remake it with "
                f"`aerogs run{config_hint} --until {row.stage}`, or pass --allow-stale to use it anyway"
            )


@contextmanager
def _null(value: Any = None) -> Iterator[Any]:
    yield value
