"""The stage commands: each loads the config, runs one stage, prints its summary."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from ..errors import CheckFailed
from ..pipeline import StageResult, run_stage
from .common import (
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
)


def execute(stage: str, config, artifacts, overrides=None, backend=None, scheduler=None) -> StageResult:
    """Load the config, run ``stage``, print its summary (exit 1 after it on a failed check).

    ``overrides`` (``{section: {key: value}}``) are command-line options that change the
    config; they are validated like the file and recorded in the artifact's provenance.
    ``backend`` and ``scheduler`` choose where the stage's parallel maps run.
    """
    cfg, folder, hint = load(config, artifacts)
    if overrides:
        cfg = apply_overrides(cfg, overrides)
    with executor_for(cfg, backend, scheduler) as ex, progress_bars() as progress:
        return run_and_show(stage, cfg, folder, hint, progress, executor=ex)


def run_and_show(stage: str, cfg, folder, hint: str, progress, *, lock: bool = True, executor=None) -> StageResult:
    """Run one stage and print its summary; a failed check prints it too, then re-raises."""
    start = len(executor.stats) if executor is not None else 0
    try:
        result = run_stage(stage, cfg, folder, config_hint=hint, progress=progress, lock=lock, executor=executor)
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


def register(app: typer.Typer) -> None:
    @app.command()
    @handle_errors
    def sample(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None) -> None:
        """Sample the configuration space: M, N, G, B per state -> samples.h5."""
        execute("sample", config, artifacts)

    @app.command()
    @handle_errors
    def elbow(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, backend: BackendOpt = None,
              scheduler: SchedulerOpt = None) -> None:  # fmt: skip
        """Sweep K: SSE(K), the elbow and the certifiable K -> elbow.h5, elbow.png."""
        execute("elbow", config, artifacts, backend=backend, scheduler=scheduler)

    @app.command()
    @handle_errors
    def cluster(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None) -> None:
        """K-Means partition and nominal models -> clusters.h5."""
        execute("cluster", config, artifacts)

    @app.command()
    @handle_errors
    def bound(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None) -> None:
        """Per-cluster uncertainty bounds and held-out coverage -> bounds.h5, uncertainty.png."""
        execute("bound", config, artifacts)

    @app.command()
    @handle_errors
    def tune(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, backend: BackendOpt = None,
              scheduler: SchedulerOpt = None) -> None:  # fmt: skip
        """Tune a certified robust PD controller per cluster -> gains.h5, beta.png (exit 1 if any beta < beta_min)."""
        execute("tune", config, artifacts, backend=backend, scheduler=scheduler)

    @app.command()
    @handle_errors
    def validate(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None, backend: BackendOpt = None,
              scheduler: SchedulerOpt = None) -> None:  # fmt: skip
        """Dense-grid beta (general mu routine), held-out coverage, closed-loop Monte Carlo -> validation.h5 (exit 1 on fail)."""
        execute("validate", config, artifacts, backend=backend, scheduler=scheduler)

    @app.command()
    @handle_errors
    def simulate(
        config: ConfigOpt = DEFAULT_CONFIG,
        artifacts: ArtifactsOpt = None,
        controller: Annotated[
            Optional[str],
            typer.Option("--controller", help="scheduled | hard-switch | global | computed-torque | scheduled-c [default: from config]."),
        ] = None,
        compare: Annotated[bool, typer.Option("--compare", help="Also run every controller of simulate.compare; write comparison.md/.csv.")] = False,
        engine: Annotated[Optional[str], typer.Option("--engine", help="compiled | python [default: from config].")] = None,
    ) -> None:
        """Closed-loop run on the true plant -> simulation.h5, tracking.png, clusters.png, rmse.png (exit 1 on divergence)."""
        sim = {"controller": controller} if controller else {}
        if engine:
            sim["engine"] = engine
        if compare:
            sim["comparison"] = True
        execute("simulate", config, artifacts, overrides={"simulate": sim} if sim else None)
