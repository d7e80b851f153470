"""``aerogs run`` (every missing or stale stage, in order) and ``aerogs status``."""

from __future__ import annotations

from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from ..artifacts import STAGES
from ..errors import CheckFailed, InputError
from ..pipeline import REGISTRY, artifacts_lock, status
from .common import (
    ArtifactsOpt,
    BackendOpt,
    ConfigOpt,
    DEFAULT_CONFIG,
    SchedulerOpt,
    console,
    executor_for,
    handle_errors,
    load,
    progress_bars,
)
from .stages import run_and_show

_STYLE = {"fresh": "green", "stale": "yellow", "missing": "red"}


def _status_table(rows) -> Table:
    table = Table(title="pipeline status", title_justify="left")
    for col in ("stage", "state", "why", "artifact"):
        table.add_column(col, overflow="fold")
    for r in rows:
        why = escape("; ".join(r.reasons)) if r.state != "fresh" else ""
        table.add_row(r.stage, f"[{_STYLE[r.state]}]{r.state}[/]", why, escape(str(r.path)))
    return table


def register(app: typer.Typer) -> None:
    @app.command("status")
    @handle_errors
    def status_cmd(config: ConfigOpt = DEFAULT_CONFIG, artifacts: ArtifactsOpt = None) -> None:
        """Show every stage: missing, fresh or stale, and why."""
        cfg, folder, _ = load(config, artifacts)
        console.print(_status_table(status(cfg, folder)))

    @app.command("run")
    @handle_errors
    def run_cmd(
        config: ConfigOpt = DEFAULT_CONFIG,
        artifacts: ArtifactsOpt = None,
        force: Annotated[bool, typer.Option("--force", help="Rerun every stage, fresh or not.")] = False,
        until: Annotated[Optional[str], typer.Option("--until", help="Last stage to run.")] = None,
        keep_going: Annotated[bool, typer.Option("--keep-going", help="Continue after a failed check.")] = False,
        backend: BackendOpt = None,
        scheduler: SchedulerOpt = None,
    ) -> None:
        """Run every missing or stale stage in order (exit 1 if a check failed)."""
        cfg, folder, hint = load(config, artifacts)
        order = [s for s in STAGES if s in REGISTRY]
        if until is not None:
            if until not in order:
                raise InputError(f"--until: unknown stage {until!r} (one of {', '.join(order)})")
            order = order[: order.index(until) + 1]
        failed: list[str] = []
        ran = 0
        with artifacts_lock(folder), executor_for(cfg, backend, scheduler) as ex, progress_bars() as progress:
            for stage in order:
                state = {r.stage: r for r in status(cfg, folder)}[stage]
                if state.state == "fresh" and not force:
                    continue
                why = "forced" if force and state.state == "fresh" else "; ".join(state.reasons)
                console.print(f"[bold]{stage}[/]: {escape(why)}", highlight=False)
                ran += 1
                try:
                    run_and_show(stage, cfg, folder, hint, progress, lock=False, executor=ex)
                except CheckFailed as exc:
                    failed.append(str(exc))
                    if not keep_going:
                        break
        if not ran:
            console.print("every stage is fresh; nothing to do (use --force to rerun)")
        if failed:
            raise CheckFailed(" | ".join(failed))
