"""``aerogs run`` (every missing or stale stage, in order) and ``aerogs status``."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape

from ..core.errors import CheckFailed, InputError
from ..core.limits import check_resources
from ..pipeline import artifacts_lock, check_engine, lock_holder, stage_order, status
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
    print_rows,
    progress_bars,
)
from .stages import run_and_show

_STYLE = {"fresh": "green", "stale": "yellow", "missing": "red"}


def _status_rows(rows, running: tuple[int, str] | None = None) -> list[tuple[str, str, str, str]]:
    out = []
    for r in rows:
        why = escape("; ".join(r.reasons)) if r.state != "fresh" else ""
        state = f"[{_STYLE[r.state]}]{r.state}[/]"
        if running is not None and running[1] == r.stage:
            state += f" [bold]running (pid {running[0]})[/]"
        out.append((r.stage, state, why, escape(str(r.path))))
    return out


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.1f} s"
    m, s = divmod(int(round(seconds)), 60)
    return f"{m} min {s:02d} s" if m < 60 else f"{m // 60} h {m % 60:02d} min"


def _closing(ran: int, elapsed: float, folder: Path) -> str:
    report = folder / "validation.md"
    tail = f", report {report}" if report.exists() else ""
    return f"done: {ran} stage{'s' if ran != 1 else ''} in {_duration(elapsed)}, results in {folder}{tail}"


def register(app: typer.Typer) -> None:
    @app.command("status")
    @handle_errors
    def status_cmd(
        config: ConfigOpt = DEFAULT_CONFIG,
        artifacts: ArtifactsOpt = None,
        verify: Annotated[bool, typer.Option("--verify", help="Read every artifact and check its content hash.")] = False,
    ) -> None:
        """Show every stage: missing, fresh or stale, and why (and what runs now)."""
        cfg, folder, _ = load(config, artifacts)
        running = lock_holder(folder)
        if running is not None:
            what = f", stage {running[1]}" if running[1] else ""
            console.print(f"[bold]running (pid {running[0]}){escape(what)}[/] in {escape(str(folder))}", highlight=False)
        print_rows("pipeline status", _status_rows(status(cfg, folder, verify=verify), running),
                   headers=("stage", "state", "why", "artifact"))  # fmt: skip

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
        """Run every missing, stale or damaged stage in order (exit 1 if a check failed)."""
        cfg, folder, hint = load(config, artifacts)
        order = list(stage_order())
        if until is not None:
            if until not in order:
                raise InputError(f"--until: unknown stage {until!r} (one of {', '.join(order)})")
            order = order[: order.index(until) + 1]
        check_resources(cfg, order)  # before anything is read or written
        # the compiled engine too (not minutes of stages later at validate)
        todo = order if force else [r.stage for r in status(cfg, folder) if r.stage in order and r.state != "fresh"]
        check_engine(cfg, todo)
        failed: list[str] = []
        ran = 0
        t0 = time.perf_counter()
        verified: dict = {}
        with artifacts_lock(folder), executor_for(cfg, backend, scheduler) as ex, progress_bars() as progress:
            for stage in order:
                # every artifact is read back and its content hash checked before it is trusted
                state = {r.stage: r for r in status(cfg, folder, verify=True, cache=verified)}[stage]
                if state.state == "fresh" and not force:
                    continue
                why = "forced" if force and state.state == "fresh" else "; ".join(state.reasons)
                console.print(f"[bold]{stage}[/]: {escape(why)}", highlight=False)
                ran += 1
                try:
                    run_and_show(stage, cfg, folder, hint, progress, lock=False, allow_stale=True, executor=ex,
                                 config_path=config)  # fmt: skip
                except CheckFailed as exc:
                    failed.append(str(exc))
                    if not keep_going:
                        break
        if not ran:
            console.print("every stage is fresh; nothing to do (use --force to rerun)")
        console.print(escape(_closing(ran, time.perf_counter() - t0, folder)), highlight=False, soft_wrap=True)
        if failed:
            raise CheckFailed(" | ".join(failed))
