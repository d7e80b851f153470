"""Running stages: declarations, order, inputs, provenance, locking, staleness.

A stage is declared once, in its module (:class:`StageSpec`): its artifact's file name
and schema, the config sections and values it reads, the stages whose artifacts it
reads, its figures and reports, and a builder that turns the config and those artifacts
into datasets.  The declaration is enforced: the builder gets a :class:`Context` that
hands out only what was declared.  :func:`stage_order` orders the stages by their
declared inputs; :func:`run_stage` executes one stage under the artifacts folder's lock
and writes its artifact atomically; :func:`status` compares what the config declares
now with what each artifact recorded when it was made (DVC-style: content hashes, and
the reason a stage is stale).
"""

from __future__ import annotations

import fcntl
import hashlib
import heapq
import json
import os
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from graphlib import CycleError, TopologicalSorter
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Iterator, Mapping

from ..artifacts import SCHEMA_VERSION, Artifact, Dataset, read_artifact, write_artifact
from ..core.config import Config, config_to_json, section_hash, toml_name
from .contract import EXECUTION, ConfigView, config_path_error, config_view
from ..core.errors import (ArtifactError, CheckFailed, LockError, StageContractError, StageGraphError, StaleInputError,
                     StorageError, UndeclaredOutput, UndeclaredRead, os_error_message)
from ..execution import Executor, LazyExecutor, LocalExecutor, check_settings, open_executor, resolve_settings
from ..execution.workers import workers_exit_with_parent

__all__ = [
    "StageSpec",
    "StageOutput",
    "Context",
    "StageResult",
    "StageStatus",
    "REGISTRY",
    "register",
    "registry",
    "stage_order",
    "default_artifacts_dir",
    "run_stage",
    "status",
    "artifacts_lock",
    "lock_holder",
    "outputs_record",
    "engine_stages",
    "check_engine",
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
    warnings : list of str
        Things the user should know that are not failures (the command prints them).
    """

    datasets: dict[str, Dataset]
    attrs: dict[str, Any]
    seed: int = -1
    summary: list[tuple[str, str]] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    figures: dict[str, Callable[[Path], None]] = field(default_factory=dict)
    after_write: Callable[[], None] | None = None
    volatile_attrs: tuple[str, ...] = ()
    warnings: list[str] = field(default_factory=list)


@dataclass
class Context:
    """What a builder gets, and only what its stage declares: the config, its inputs,
    progress, the executor of its parallel maps (:mod:`aerogs_cli.execution`).

    ``cfg`` is the stage's read-only :class:`~aerogs_cli.pipeline.contract.ConfigView`: a section
    or value outside its ``sections`` and ``ignore`` (but ``[execution]``) raises
    :class:`~aerogs_cli.core.errors.UndeclaredRead`, and so does :meth:`input` for a stage
    outside ``inputs`` (those the config chose) and :meth:`peek` outside ``peeks``.
    ``artifacts_dir`` is where the artifact is written (and a stage's scratch files,
    such as tune's checkpoints, are kept); ``inputs_dir`` is where the inputs are read
    (the artifacts folder unless a mission flies a finished design from another folder).
    ``reads`` collects the declared config paths the builder read.
    """

    cfg: ConfigView
    artifacts_dir: Path
    config_hint: str = ""
    progress: ProgressFn | None = None
    loaded: dict[str, Artifact] = field(default_factory=dict)
    executor: Executor = field(default_factory=LocalExecutor)
    inputs_dir: Path | None = None
    on_warning: Callable[[str], None] | None = None
    warnings: list[str] = field(default_factory=list)
    stage: str = ""
    inputs: tuple[str, ...] = ()
    peeks: tuple[str, ...] = ()
    reads: set[str] = field(default_factory=set)

    def warn(self, text: str) -> None:
        """Something the user should know now (before a long run or a failure)."""
        self.warnings.append(text)
        if self.on_warning is not None:
            self.on_warning(text)

    def input(self, stage: str) -> Artifact:
        """Read (once) the artifact of an upstream stage; it is recorded in the provenance.

        Raises
        ------
        UndeclaredRead
            ``stage`` is not an input this stage reads under this config.
        """
        if stage not in self.inputs:
            raise UndeclaredRead(
                f"stage {self.stage!r} read the input {stage!r}, which it does not declare "
                f"(its inputs under this config: {', '.join(self.inputs) or 'none'})", self.stage, stage, "input",
            )  # fmt: skip
        if stage not in self.loaded:
            path = (self.inputs_dir or self.artifacts_dir) / registry()[stage].filename
            self.loaded[stage] = read_artifact(path, stage, self.config_hint)
        return self.loaded[stage]

    def peek(self, stage: str) -> Mapping[str, Any] | None:
        """The root attributes of another stage's artifact, for a summary row only.

        A peek is not an input: it is not recorded, orders nothing and never makes the
        stage stale, so nothing it returns may shape a dataset or attribute (read an
        input for that).  The stage declares it (``peeks``).

        Returns
        -------
        mapping or None
            Read-only root attributes; None when the artifact is missing, unreadable or
            not that stage's.

        Raises
        ------
        UndeclaredRead
            ``stage`` is not in the stage's ``peeks``.
        """
        if stage not in self.peeks:
            raise UndeclaredRead(f"stage {self.stage!r} peeked at {stage!r}, which it does not declare (peeks)",
                                 self.stage, stage, "peek")  # fmt: skip
        import h5py

        path = (self.inputs_dir or self.artifacts_dir) / registry()[stage].filename
        try:
            with h5py.File(path, "r") as f:
                attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        except (OSError, ValueError):
            return None
        return MappingProxyType(attrs) if attrs.get("stage") == stage else None

    def report(self, task: str, done: int, total: int) -> None:
        if self.progress is not None:
            self.progress(task, done, total)


@dataclass(frozen=True, kw_only=True)
class StageSpec:
    """A declared stage: everything it touches, in one place (its module).

    Attributes
    ----------
    name : str
        The stage (and its command).
    filename : str
        Its artifact's file name in the artifacts folder (``"samples.h5"``).
    build : callable
        ``Context -> StageOutput``.
    sections : tuple of str
        Config sections (``"tune"``) or single values (``"bound.bias"``) the stage reads;
        their hashes make it stale.  ``[execution]`` is never declared (it never changes
        a result) and is always readable.
    ignore : tuple of str
        Dotted fields the stage may read that do not change its result (``n_jobs``):
        inside a declared section they are left out of its hash; on their own they are
        readable and never hashed.
    inputs : tuple of str
        Every upstream stage whose artifact the stage may read (the pipeline's graph).
    choose_inputs : callable, optional
        ``cfg -> tuple of stage names``, the inputs this config makes the stage read (a
        subset of ``inputs``; default: all of them).  It sees the stage's config view.
    peeks : tuple of str
        Stages whose artifact the builder may glance at for its printed summary only
        (:meth:`Context.peek`): not an input, so it neither orders nor makes stale.
    after : tuple of str
        Stages that run first when both run, with no data passing (an ordering only,
        e.g. the certificate before the flight): never an input, never makes stale.
    required_datasets, required_attrs : tuple of str
        What the artifact must hold (:data:`aerogs_cli.artifacts.REQUIRED_DATASETS`,
        ``REQUIRED_ATTRS``: the public schema); more may be written.
    outputs : tuple of str
        Every figure or report the stage may write beside its artifact; those a run does
        not write are removed, so that nothing left over looks current.
    description : str
        One line for ``--help`` and the docs.
    """

    name: str
    filename: str
    build: Callable[[Context], StageOutput]
    sections: tuple[str, ...] = ()
    ignore: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()
    choose_inputs: Callable[[Config], tuple[str, ...]] | None = None
    peeks: tuple[str, ...] = ()
    after: tuple[str, ...] = ()
    required_datasets: tuple[str, ...] = ()
    required_attrs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    description: str = ""

    def inputs_for(self, cfg: Config) -> tuple[str, ...]:
        """The inputs the stage reads under ``cfg`` (a subset of :attr:`inputs`).

        Raises
        ------
        StageContractError
            ``choose_inputs`` picked a stage that is not declared in :attr:`inputs`.
        """
        if self.choose_inputs is None:
            return self.inputs
        chosen = tuple(self.choose_inputs(config_view(cfg, self.name, self.sections, self.ignore)))
        stray = [s for s in chosen if s not in self.inputs]
        if stray:
            raise StageContractError(
                f"stage {self.name!r} chose inputs {stray} that it does not declare (inputs = {self.inputs})", self.name
            )
        return chosen


REGISTRY: dict[str, StageSpec] = {}


def _check_spec(spec: StageSpec) -> None:
    """Refuse a declaration that cannot hold (types, config paths, file names)."""

    def fail(why: str):
        raise StageContractError(f"stage {spec.name!r}: {why}", spec.name)

    if not spec.name.isidentifier():
        fail("the name must be an identifier")
    for name in ("sections", "ignore", "inputs", "peeks", "after", "required_datasets", "required_attrs", "outputs"):
        value = getattr(spec, name)
        if not isinstance(value, tuple) or not all(isinstance(v, str) for v in value):
            fail(f"{name} must be a tuple of str, got {value!r}")
    for path in spec.sections + spec.ignore:
        why = config_path_error(path)
        if why:
            fail(f"declares {why}")
        if path.split(".")[0] == EXECUTION:
            fail(f"declares {path!r}: [execution] never changes a result and is always readable")
    if spec.name in spec.inputs + spec.peeks + spec.after:
        fail("names itself as an input, peek or predecessor")
    if not spec.filename or "/" in spec.filename or spec.filename in spec.outputs:
        fail(f"bad artifact file name {spec.filename!r}")
    for other in REGISTRY.values():
        clash = {other.filename, *other.outputs} & {spec.filename, *spec.outputs}
        if other.name != spec.name and clash:
            fail(f"writes {', '.join(sorted(clash))}, which stage {other.name!r} writes")


def register(spec: StageSpec) -> StageSpec:
    """Add a stage to the pipeline (its module calls this once, at import).

    Raises
    ------
    StageContractError
        The declaration is inconsistent, or another stage has its name or a file name.
    """
    old = REGISTRY.get(spec.name)
    if old is not None and old is not spec:
        raise StageContractError(f"stage {spec.name!r} is already registered", spec.name)
    _check_spec(spec)
    # a cycle among the stages known so far is refused now; names not registered yet
    # may come with a later module, and are checked at first use (stage_order)
    known = {**REGISTRY, spec.name: spec}
    _topological(known, {n: tuple(u for u in _edges(s) if u in known) for n, s in known.items()})
    REGISTRY[spec.name] = spec
    return spec


def registry() -> dict[str, StageSpec]:
    """The declared stages, registered on first use (importing :mod:`aerogs_cli.stages`),
    so that a library user needs no import of the CLI or of the stage modules."""
    from .. import stages  # noqa: F401  (each stage module registers itself)

    return REGISTRY


def _edges(spec: StageSpec) -> tuple[str, ...]:
    """The stages that come before ``spec``: every possible input, and its ``after``."""
    return spec.inputs + spec.after


def _topological(specs: dict[str, StageSpec], edges: dict[str, tuple[str, ...]]) -> tuple[str, ...]:
    """A topological order of ``edges`` (stage -> its predecessors); among the stages
    ready together, the one declared (registered) first comes first."""
    rank = {name: i for i, name in enumerate(specs)}
    graph = TopologicalSorter(edges)
    try:
        graph.prepare()
    except CycleError as exc:
        cycle = exc.args[1]  # each an immediate predecessor of the next
        raise StageGraphError(f"the declared inputs make a cycle: {' -> '.join(cycle)} (each comes before the next)",
                              cycle[0]) from None  # fmt: skip
    ready: list[tuple[int, str]] = []
    order: list[str] = []
    while graph.is_active():
        for name in graph.get_ready():
            heapq.heappush(ready, (rank[name], name))
        _, name = heapq.heappop(ready)
        order.append(name)
        graph.done(name)
    return tuple(order)


def stage_order() -> tuple[str, ...]:
    """The registered stages in pipeline order: a topological order of their declared
    inputs (and ``after``), ties broken by declaration order.

    Raises
    ------
    StageGraphError
        A stage names an input, peek or predecessor that is not registered, or the
        declarations make a cycle.
    """
    specs = registry()
    for spec in specs.values():
        for kind, names in (("input", spec.inputs), ("peek", spec.peeks), ("predecessor (after)", spec.after)):
            unknown = [n for n in names if n not in specs]
            if unknown:
                raise StageGraphError(
                    f"stage {spec.name!r} declares the {kind} {', '.join(map(repr, unknown))}, which is not a "
                    f"registered stage (registered: {', '.join(specs)})", spec.name,
                )  # fmt: skip
    return _topological(specs, {name: _edges(spec) for name, spec in specs.items()})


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


def default_artifacts_dir(config_path: str | Path) -> Path:
    """``artifacts/<config file stem>/``, relative to the working directory."""
    return Path("artifacts") / Path(config_path).stem


LOCK_NAME = ".aerogs.lock"
_HELD: dict[Path, int] = {}  # folders this process holds the lock of -> lock file descriptor


def make_folder(folder: Path) -> None:
    """Create an artifacts folder (and parents), as a :class:`StorageError` on failure."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "create the artifacts folder", folder)) from None
    try:  # a real write says why (read-only, immutable, ...), where os.access may not
        fd, probe = tempfile.mkstemp(prefix=".aerogs-probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "write into", folder)) from None


def _check_replaceable(paths) -> None:
    """Refuse before work when an existing output cannot be replaced (immutable, append-only)."""
    for path in paths:
        if path.exists() and not os.access(path, os.W_OK):
            try:
                with open(path, "r+b"):
                    pass
            except OSError as exc:
                raise StorageError(os_error_message(exc, "replace", path)) from None


@contextmanager
def artifacts_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on an artifacts folder, or refuse at once.

    The lock file holds ``"<pid> <stage>"``, so that ``status`` can say who runs what.

    Raises
    ------
    LockError
        Another process holds the lock.
    StorageError
        The folder or its lock file cannot be created or written.
    """
    folder = Path(folder)
    created = not folder.exists()
    make_folder(folder)
    lock_path = folder / LOCK_NAME
    try:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "write into", folder)) from None
    key = folder.resolve()
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").split()
            pid = holder[0] if holder else "unknown"
            raise LockError(
                f"{folder} is in use by another aerogs process (pid {pid}); wait for it or use another --artifacts folder"
            ) from None
        _write_lock(fd, lock_path, str(os.getpid()))
        _HELD[key] = fd
        yield
    finally:
        _HELD.pop(key, None)
        os.close(fd)
        if created and [p.name for p in folder.iterdir()] == [LOCK_NAME]:
            lock_path.unlink(missing_ok=True)  # a folder this call made, and nothing came of it
            folder.rmdir()


def _write_lock(fd: int, lock_path: Path, text: str) -> None:
    """Write ``"<pid> [<stage>]"`` into the lock file; a full disk is refused here, naming
    it, before any work (nothing could be written after the work either)."""
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, text.encode(), 0)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "write", lock_path)) from None


def _note_lock(folder: Path, stage: str) -> None:
    """Record in the held lock file which stage runs now."""
    fd = _HELD.get(Path(folder).resolve())
    if fd is not None:
        _write_lock(fd, Path(folder) / LOCK_NAME, f"{os.getpid()} {stage}")


def lock_holder(folder: str | Path) -> tuple[int, str] | None:
    """``(pid, stage)`` of the process running in ``folder``, or None when it is idle.

    Never creates anything: a folder without a lock file is idle.
    """
    path = Path(folder) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            words = os.pread(fd, 128, 0).decode(errors="replace").split()
            pid = int(words[0]) if words and words[0].isdigit() else -1
            return pid, (words[1] if len(words) > 1 else "")
        except OSError:
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


# --------------------------------------------------------------------------------------
# a stage's other outputs (figures, reports): written atomically, recorded with hashes
# --------------------------------------------------------------------------------------


#: Hidden subfolder of an artifacts folder with one record per stage of its figures and reports.
OUTPUTS_DIR = ".outputs"


def outputs_record(folder: Path, stage: str) -> Path:
    """The hidden file that records a stage's figures and reports and their hashes."""
    return Path(folder) / OUTPUTS_DIR / f"{registry()[stage].filename}.json"


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _write_output(folder: Path, name: str, draw: Callable[[Path], None]) -> Path:
    """Draw one figure or report to a temporary file beside it, then move it into place."""
    final = folder / name
    for old in folder.glob(f".{name}.*.tmp{final.suffix}"):
        old.unlink(missing_ok=True)  # left by a killed run (the folder lock is held)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=f".tmp{final.suffix}", dir=folder)
        os.close(fd)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "write", final)) from None
    try:
        draw(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, final)
    except OSError as exc:  # a full disk, mostly: named by the file it was writing
        Path(tmp).unlink(missing_ok=True)
        raise StorageError(os_error_message(exc, "write", final)) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return final


def _read_record(folder: Path, stage: str) -> dict | None:
    try:
        return json.loads(outputs_record(folder, stage).read_text())
    except (OSError, ValueError):
        return None


def _outputs_reasons(folder: Path, stage: str, content_sha256: str) -> list[str]:
    """Why a stage's recorded figures and reports are not what its artifact made."""
    rec = _read_record(folder, stage)
    if rec is None or not isinstance(rec.get("files"), dict):
        return ["its figures and reports are not recorded (remake them)"]
    if rec.get("artifact_sha256") != content_sha256:
        return ["its figures and reports were made from another artifact"]
    reasons = []
    for name, digest in sorted(rec["files"].items()):
        path = Path(folder) / name
        if not path.is_file():
            reasons.append(f"output {name} is missing")
        elif _file_sha256(path) != digest:
            reasons.append(f"output {name} is damaged or was modified")
    return reasons


def stage_section_hashes(cfg: Config, spec: "StageSpec") -> dict[str, str]:
    """Hash of each config section or value a stage reads (its ``ignore`` fields left out)."""
    return {s: section_hash(cfg, (s,), spec.ignore) for s in spec.sections}


def _provenance(cfg: Config, spec: StageSpec, ctx: Context, seed: int, elapsed: float, declared: Config) -> dict:
    # the sections' hashes are those of the declared config (the file), so that a
    # command-line option (--compare, --controller) does not make the result stale;
    # config_json is the config the stage actually ran with
    return {
        "config_json": config_to_json(cfg),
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
    """
    if cfg.simulate.engine != "compiled" or not engine_stages(stages):
        return
    from ..flight.build import load_runtime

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
    held = artifacts_lock(folder) if lock else _null()
    if executor is None:
        settings = resolve_settings(cfg.execution)
        check_settings(settings)
        opened = LazyExecutor(lambda: open_executor(settings), settings.backend)
    with held, (_null(executor) if executor is not None else opened) as ex:
        reads: set[str] = set()
        view = config_view(cfg, stage, spec.sections, spec.ignore, reads)
        ctx = Context(cfg=view, artifacts_dir=folder, config_hint=config_hint, progress=progress, executor=ex,
                      inputs_dir=src, on_warning=on_warning, stage=stage, inputs=spec.inputs_for(cfg),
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
        prov = _provenance(cfg, spec, ctx, out.seed, elapsed, declared)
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


def _write_outputs(folder: Path, stage: str, spec: StageSpec, out: StageOutput, content: str) -> list[Path]:
    """Draw the figures and reports atomically, record their hashes, remove leftovers."""
    record = outputs_record(folder, stage)
    previous = _read_record(folder, stage) or {}
    record.unlink(missing_ok=True)  # until every output is in place, none is trusted
    figures, hashes = [], {}
    for fname, draw in out.figures.items():
        fpath = _write_output(folder, fname, draw)
        figures.append(fpath)
        hashes[fname] = _file_sha256(fpath)
    leftovers = set(spec.outputs) | set(previous.get("files", {}) if isinstance(previous.get("files"), dict) else ())
    for name in sorted(leftovers - set(hashes)):
        (folder / name).unlink(missing_ok=True)
    text = json.dumps({"stage": stage, "artifact_sha256": content, "files": hashes}, sort_keys=True, indent=1)
    record.parent.mkdir(exist_ok=True)
    _write_output(record.parent, record.name, lambda p: p.write_text(text))
    return figures


def _refuse_stale_inputs(stage: str, declared: Config, folder: Path, config_hint: str) -> None:
    """Raise :class:`StaleInputError` when an input of ``stage`` is stale (not when missing:
    reading it then says so)."""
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


@dataclass(frozen=True)
class StageStatus:
    """Where one stage stands: ``missing``, ``fresh`` or ``stale``, and why."""

    stage: str
    state: str
    reasons: tuple[str, ...]
    path: Path


def status(cfg: Config, artifacts_dir: str | Path, *, verify: bool = False, cache: dict | None = None) -> list[StageStatus]:
    """Compare every registered stage's artifact with what the config declares now.

    A stage is stale when its config sections changed, an input's content changed (or
    its input is itself missing/stale and so will be remade), its schema is older, it
    cannot be read, or one of its figures or reports is missing, damaged or was made
    from another artifact.  Stages are reported in pipeline order.

    Parameters
    ----------
    verify : bool
        Also read every artifact in full and check its content hash (flipped bytes, a
        deleted or edited dataset make it stale: "damaged").
    cache : dict, optional
        Verification results by file identity (path, inode, size, mtime), reused across
        calls so that ``run`` verifies each file once.
    """
    folder = Path(artifacts_dir)
    out: list[StageStatus] = []
    current: dict[str, str | None] = {}  # stage -> content hash on disk (None if missing/unreadable)
    upstream_bad: dict[str, bool] = {}
    reg = registry()
    for stage in stage_order():
        spec = reg[stage]
        path = folder / spec.filename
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
            out.append(StageStatus(stage, "missing", ("not made yet",), path))
            continue
        except (OSError, ValueError):
            current[stage] = None
            upstream_bad[stage] = True
            out.append(StageStatus(stage, "stale", ("artifact unreadable (truncated or corrupt)",), path))
            continue
        current[stage] = str(attrs.get("content_sha256", ""))
        if verify:
            damage = _verify(path, stage, cache)
            if damage:
                current[stage] = None
                upstream_bad[stage] = True
                out.append(StageStatus(stage, "stale", (damage,), path))
                continue
        if attrs.get("stage") != stage:
            reasons.append(f"file holds stage {attrs.get('stage')!r}")
        if attrs.get("schema_version") != SCHEMA_VERSION:
            reasons.append(f"schema version {attrs.get('schema_version')} (now {SCHEMA_VERSION})")
        recorded = json.loads(attrs.get("sections_json", "{}"))
        now = stage_section_hashes(cfg, spec)
        for sec in spec.sections:
            what = f"config section [{toml_name(sec)}]" if "." not in sec else f"config value {toml_name(sec)}"
            if sec not in recorded:  # made before the stage declared it
                reasons.append(f"now also reads {what}")
            elif recorded[sec] != now[sec]:
                reasons.append(f"{what} changed")
        rec_inputs = {d["stage"]: d["content_sha256"] for d in json.loads(attrs.get("inputs_json", "[]"))}
        for name in spec.inputs_for(cfg):
            up = reg[name].filename
            if name not in rec_inputs:
                reasons.append(f"now also reads {up}")
            elif upstream_bad.get(name):
                reasons.append(f"input {up} will be remade")
            elif current.get(name) != rec_inputs[name]:
                reasons.append(f"input {up} changed")
        # a damaged figure remakes its stage, but the artifact comes out the same (the
        # runs are deterministic), so the stages downstream stay fresh
        upstream_bad[stage] = bool(reasons)
        if not reasons:
            reasons += _outputs_reasons(folder, stage, current[stage])
        out.append(StageStatus(stage, "stale" if reasons else "fresh", tuple(reasons), path))
    return out


def _verify(path: Path, stage: str, cache: dict | None) -> str:
    """"" when ``path`` reads back with its content hash, else why it is damaged."""
    st = path.stat()
    key = (str(path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns)
    if cache is not None and key in cache:
        return cache[key]
    try:
        read_artifact(path, stage)
        why = ""
    except ArtifactError as exc:
        text = str(exc)
        why = "damaged: " + text.split(": run `")[0].replace(f"{path} ", "", 1)
    if cache is not None:
        cache[key] = why
    return why
