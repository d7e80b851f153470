"""The stage commands: each loads the config, runs one stage, prints its summary.

Every registered stage gets :func:`stage_command`, derived from its declaration (help
from its description and files; ``-c``, ``--artifacts``, ``--allow-stale``,
``--backend``, ``--scheduler``); ``simulate`` has its own command for its options
(``--controller``, ``--compare``, ``--design`` ...).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from ..core.registry import CONTROLLERS
from ..core.errors import CheckFailed, InputError
from ..pipeline import StageResult, StageSpec, registry, run_stage, stage_order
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
        return run_and_show(stage, cfg, folder, hint, progress, declared=declared, allow_stale=allow_stale, executor=ex,
                            config_path=config)  # fmt: skip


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
    """One command per registered stage, in pipeline order: :func:`stage_command` for
    every stage but ``simulate``, whose command has its own options."""
    for name in stage_order():
        if name == "simulate":
            _register_simulate(app)
        else:
            app.command(name, help=_help(registry()[name]))(stage_command(name))


def _register_simulate(app: typer.Typer) -> None:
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
        allow_uncertified: Annotated[
            bool, typer.Option("--allow-uncertified", help="With --design: fly a design that is not validated, was edited "
                               "after its validation, or failed it (with a warning).")
        ] = False,  # fmt: skip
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
            fly_mission(design, config, out, artifacts, overrides, allow_uncertified=allow_uncertified)
            return
        if out is not None:
            raise InputError("--out goes with --design (a stage writes into --artifacts)")
        if allow_uncertified:
            raise InputError("--allow-uncertified goes with --design (the simulate stage flies its own artifacts folder)")
        execute("simulate", config, artifacts, overrides=overrides, allow_stale=allow_stale)


def fly_mission(design_dir: Path, mission: Path, out: Optional[Path], artifacts: Optional[Path], overrides, *,
                allow_uncertified: bool = False) -> StageResult:  # fmt: skip
    """``simulate --design D -c mission.toml --out O``: the design is only read.

    The design passes the design-identity check (:func:`aerogs_cli.design.folder.load_design`);
    ``--out`` may not be a design folder (symlinks followed); the default run folder
    ``runs/<mission stem>/`` is refused when it holds the run of another mission file of
    the same name.
    """
    from ..design.check import refuse_design_destination
    from ..design.folder import load_design
    from ..simulation.mission import default_run_folder, mission_config, refuse_other_mission

    if artifacts is not None:
        raise InputError("--artifacts and --design exclude each other: a mission writes to --out")
    design = load_design(design_dir, allow_uncertified=allow_uncertified)
    declared, notes = mission_config(design, mission)
    cfg = apply_overrides(declared, overrides) if overrides else declared
    folder = Path(os.path.abspath(out if out is not None else default_run_folder(mission)))
    refuse_design_destination(out if out is not None else folder, design.folder)
    if out is None:
        refuse_other_mission(folder, mission, design_dir)
    if design.uncertified:
        warn(f"{design.uncertified}; flying it anyway (--allow-uncertified)")
    for note in notes:
        warn(note)
    with progress_bars() as progress:
        return run_and_show("simulate", cfg, folder, design.hint, progress, declared=declared, inputs_dir=design.folder,
                            config_path=mission, folder_option="--out")  # fmt: skip
