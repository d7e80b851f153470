"""The stage commands: each loads the config, runs one stage, prints its summary.

The built-in stages have hand-written commands (their help, simulate's options); any
other registered stage gets :func:`stage_command`, derived from its declaration.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..laws.registry import CONTROLLERS
from ..core.errors import CheckFailed, InputError
from ..pipeline import StageResult, StageSpec, registry, run_stage
from .common import (
    AllowStaleOpt,
    ArtifactsOpt,
    BackendOpt,
    ConfigOpt,
    DEFAULT_CONFIG,
    SchedulerOpt,
    apply_overrides,
    executor_for,
    handle_errors,
    load,
    print_map_stats,
    print_summary,
    progress_bars,
    warn,
)


def execute(stage: str, config, artifacts, overrides=None, *, allow_stale: bool = False, backend=None,
            scheduler=None) -> StageResult:  # fmt: skip
    """Load the config, run ``stage``, print its summary (exit 1 after it on a failed check).

    ``overrides`` (``{section: {key: value}}``) are command-line options that change the
    config; they are validated like the file and recorded in the artifact's config, but
    staleness is judged on the file's config, so an option never makes a result stale.
    ``backend`` and ``scheduler`` choose where the stage's parallel maps run.
    """
    declared, folder, hint = load(config, artifacts)
    cfg = apply_overrides(declared, overrides) if overrides else declared
    with executor_for(cfg, backend, scheduler) as ex, progress_bars() as progress:
        return run_and_show(stage, cfg, folder, hint, progress, declared=declared, allow_stale=allow_stale, executor=ex)


def run_and_show(stage: str, cfg, folder, hint: str, progress, *, lock: bool = True, executor=None, **kw) -> StageResult:
    """Run one stage and print its summary; a failed check prints it too, then re-raises."""
    start = len(executor.stats) if executor is not None else 0
    try:
        result = run_stage(stage, cfg, folder, config_hint=hint, progress=progress, lock=lock, executor=executor,
                           on_warning=warn, **kw)  # fmt: skip
    except CheckFailed as exc:
        res = getattr(exc, "result", None)
        if res is not None:
            show(res)
            if executor is not None:
                print_map_stats(executor, start)
        raise
    show(result)
    if executor is not None:
        print_map_stats(executor, start)
    return result


def show(result: StageResult) -> None:
    footer = f"wrote {result.path}" + "".join(f", {p.name}" for p in result.figures)
    footer += f" in {result.elapsed_s:.2f} s"
    print_summary(result.stage, result.output.summary, footer)


def stage_command(stage: str):
    """The command of a stage without a hand-written one: ``aerogs <stage> -c --artifacts
    --allow-stale --backend --scheduler``."""

    def command(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, allow_stale: AllowStaleOpt = False,
                backend: BackendOpt = None, scheduler: SchedulerOpt = None) -> None:  # fmt: skip
        execute(stage, config, artifacts, allow_stale=allow_stale, backend=backend, scheduler=scheduler)

    command.__name__ = stage
    return handle_errors(command)


def _help(spec: StageSpec) -> str:
    writes = ", ".join((spec.filename, *spec.outputs))
    return f"{spec.description[:1].upper()}{spec.description[1:]} -> {writes}." if spec.description else f"-> {writes}."


def register(app: typer.Typer) -> None:
    _register_builtins(app)
    named = {c.name or c.callback.__name__ for c in app.registered_commands}
    for name, spec in registry().items():
        if name not in named:
            app.command(name, help=_help(spec))(stage_command(name))


def _register_builtins(app: typer.Typer) -> None:
    @app.command()
    @handle_errors
    def sample(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, allow_stale: AllowStaleOpt = False) -> None:
        """Sample the configuration space: M, N, G, B per state -> samples.h5."""
        execute("sample", config, artifacts, allow_stale=allow_stale)

    @app.command()
    @handle_errors
    def elbow(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, allow_stale: AllowStaleOpt = False,
              backend: BackendOpt = None, scheduler: SchedulerOpt = None) -> None:  # fmt: skip
        """Sweep K: SSE(K), the elbow and the certifiable K -> elbow.h5, elbow.png."""
        execute("elbow", config, artifacts, allow_stale=allow_stale, backend=backend, scheduler=scheduler)

    @app.command()
    @handle_errors
    def cluster(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, allow_stale: AllowStaleOpt = False) -> None:
        """K-Means partition and nominal models -> clusters.h5."""
        execute("cluster", config, artifacts, allow_stale=allow_stale)

    @app.command()
    @handle_errors
    def bound(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, allow_stale: AllowStaleOpt = False) -> None:
        """Per-cluster uncertainty bounds and held-out coverage -> bounds.h5, uncertainty.png."""
        execute("bound", config, artifacts, allow_stale=allow_stale)

    @app.command()
    @handle_errors
    def tune(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, allow_stale: AllowStaleOpt = False,
             backend: BackendOpt = None, scheduler: SchedulerOpt = None) -> None:  # fmt: skip
        """Tune a certified robust PD controller per cluster -> gains.h5, beta.png (exit 1 if any beta < beta_min)."""
        execute("tune", config, artifacts, allow_stale=allow_stale, backend=backend, scheduler=scheduler)

    @app.command()
    @handle_errors
    def validate(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, allow_stale: AllowStaleOpt = False,
                 backend: BackendOpt = None, scheduler: SchedulerOpt = None) -> None:  # fmt: skip
        """Dense-grid beta (general mu routine), envelope coverage, closed-loop Monte Carlo -> validation.h5 (exit 1 on fail)."""
        execute("validate", config, artifacts, allow_stale=allow_stale, backend=backend, scheduler=scheduler)

    @app.command()
    @handle_errors
    def simulate(
        config: ConfigOpt = DEFAULT_CONFIG,
        artifacts: ArtifactsOpt = None,
        controller: Annotated[
            Optional[str],
            typer.Option("--controller", help=" | ".join(CONTROLLERS) + " (default: simulate.controller of the config)."),
        ] = None,
        compare: Annotated[bool, typer.Option("--compare", help="Also run every controller of simulate.compare; write comparison.md/.csv.")] = False,
        strict_envelope: Annotated[
            bool, typer.Option("--strict-envelope", help="Refuse (exit 2) a scenario that leaves the envelope the design covers.")
        ] = False,
        design: Annotated[
            Optional[Path],
            typer.Option("--design", help=r"Fly the mission -c on this finished design folder (read only); the mission needs only \[scenario] and \[simulate]."),
        ] = None,
        out: Annotated[
            Optional[Path], typer.Option("--out", help="With --design: the mission's folder (default: runs/<mission file stem>/).", show_default=False)
        ] = None,
        engine: Annotated[Optional[str], typer.Option("--engine", help="compiled | python (default: simulate.engine of the config).")] = None,
        allow_stale: AllowStaleOpt = False,
    ) -> None:
        """Closed-loop run on the true plant -> simulation.h5, tracking.png, clusters.png, rmse.png (exit 1 on divergence)."""
        sim = {"controller": controller} if controller else {}
        if engine:
            sim["engine"] = engine
        if compare:
            sim["comparison"] = True
        if strict_envelope:
            sim["strict_envelope"] = True
        overrides = {"simulate": sim} if sim else None
        if design is not None:
            fly_mission(design, config, out, artifacts, overrides)
            return
        if out is not None:
            raise InputError("--out goes with --design (a stage writes into --artifacts)")
        execute("simulate", config, artifacts, overrides=overrides, allow_stale=allow_stale)


def fly_mission(design_dir: Path, mission: Path, out: Optional[Path], artifacts: Optional[Path], overrides) -> StageResult:
    """``simulate --design D -c mission.toml --out O``: the design is only read."""
    from ..simulation.mission import load_design, mission_config

    if artifacts is not None:
        raise InputError("--artifacts and --design exclude each other: a mission writes to --out")
    design = load_design(design_dir)
    declared, notes = mission_config(design, mission)
    cfg = apply_overrides(declared, overrides) if overrides else declared
    folder = Path(os.path.abspath(out if out is not None else Path("runs") / Path(mission).stem))
    if folder == design.folder:
        raise InputError(f"--out {folder} is the design folder: a mission never writes into its design")
    for note in notes:
        warn(note)
    hint = f" --design {design_dir} -c {mission}" + (f" --out {out}" if out is not None else "")
    with progress_bars() as progress:
        return run_and_show("simulate", cfg, folder, hint, progress, declared=declared, inputs_dir=design.folder)
