"""Stage declarations and their graph.

A stage is declared once, in its module (:class:`StageSpec`): its artifact's file name
and schema, the config sections and values it reads, the stages whose artifacts it
reads, its figures and reports, and a builder that turns the config and those artifacts
into datasets.  The declaration is enforced: the builder gets a :class:`Context` that
hands out only what was declared.  :func:`stage_order` orders the stages by their
declared inputs.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from graphlib import CycleError, TopologicalSorter
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping

from ..artifacts import Artifact, Dataset, read_artifact
from ..artifacts.schema import attach as _attach_schema
from ..core.config import Config, section_hash
from ..core.errors import CheckFailed, StageContractError, StageGraphError, UndeclaredRead
from ..core.registry import Registry
from ..execution import Executor, LocalExecutor
from .contract import EXECUTION, ConfigView, config_path_error, config_view

__all__ = ["StageOutput", "Context", "StageSpec", "REGISTRY", "register", "registry", "stage_order", "stage_section_hashes"]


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
    ``reads`` collects the declared config paths the builder read.  ``config_path`` (the
    file the config was loaded from, "" if none) and ``config_sha256`` (the hash of the
    whole config the stage runs with, as recorded in its provenance) name the config in
    a stage's reports.
    """

    cfg: ConfigView
    artifacts_dir: Path
    config_hint: str = ""
    config_path: str = ""
    config_sha256: str = ""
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


#: The stages by name, in declaration order (the one registry type; a taken name is refused).
REGISTRY: Registry[StageSpec] = Registry("stage")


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
    return REGISTRY.register(spec.name, spec)


def registry() -> Registry[StageSpec]:
    """The declared stages.  Each stage module registers itself when imported; the
    package's front door (:mod:`aerogs_cli`) imports them all, so a library user needs
    no import of the CLI or of the stage modules."""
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


# the artifact schema's tables read the declarations registered here
_attach_schema(stage_order, REGISTRY.get)


def stage_section_hashes(cfg: Config, spec: "StageSpec") -> dict[str, str]:
    """Hash of each config section or value a stage reads (its ``ignore`` fields left out)."""
    return {s: section_hash(cfg, (s,), spec.ignore) for s in spec.sections}
