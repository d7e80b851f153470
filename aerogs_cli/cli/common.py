"""Shared pieces of the command-line layer: options, error mapping, progress, output."""

from __future__ import annotations

import functools
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Callable, Iterator, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from ..config import Config, load_config
from ..errors import AerogsError, InputError
from ..execution import Executor, LazyExecutor, open_executor, resolve_settings
from ..pipeline import default_artifacts_dir

console = Console()
err_console = Console(stderr=True)

DEFAULT_CONFIG = Path("configs/paper.toml")

ConfigOpt = Annotated[Path, typer.Option("--config", "-c", help="TOML config file.")]
ArtifactsOpt = Annotated[
    Optional[Path], typer.Option("--artifacts", help="Artifacts folder [default: artifacts/<config stem>/].")
]
BackendOpt = Annotated[
    Optional[str], typer.Option("--backend", help="local | dask: where parallel work runs (default: the config's execution.backend).")
]
SchedulerOpt = Annotated[
    Optional[str],
    typer.Option("--scheduler", help="Dask scheduler address tcp://host:8786 or tls://host:8786 (selects --backend dask; "
                 "default: $AEROGS_SCHEDULER, then the config's execution.address)."),
]  # fmt: skip


def handle_errors(fn: Callable) -> Callable:
    """Map library errors to exit codes with a one-line message on stderr."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except AerogsError as exc:
            err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True)
            raise typer.Exit(exc.exit_code) from None
        except KeyboardInterrupt:
            err_console.print("interrupted")
            raise typer.Exit(130) from None

    return wrapper


def load(config: Path, artifacts: Optional[Path]) -> tuple[Config, Path, str]:
    cfg = load_config(config)
    folder = artifacts if artifacts is not None else default_artifacts_dir(config)
    hint = f" -c {config}" + (f" --artifacts {artifacts}" if artifacts is not None else "")
    return cfg, folder, hint


def apply_overrides(cfg: Config, overrides: dict) -> Config:
    """A config with some values replaced, validated like a file (ConfigError on bad values)."""
    from pydantic import ValidationError

    from ..config import ConfigError

    data = cfg.model_dump()
    for section, values in overrides.items():
        data[section].update(values)
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        raise ConfigError(f"invalid option: {loc}: {first['msg']}") from None


@contextmanager
def executor_for(cfg: Config, backend: Optional[str] = None, scheduler: Optional[str] = None) -> Iterator[Executor]:
    """The executor of ``cfg``'s ``[execution]`` section with the command-line overrides,
    for the command's duration.  It opens at the first parallel map; a Dask backend is
    then announced on stdout (with its dashboard link when one is up)."""
    if backend is not None and backend not in ("local", "dask"):
        raise InputError(f"--backend: expected local or dask, got {backend!r}")
    settings = resolve_settings(cfg.execution, backend=backend, scheduler=scheduler)

    def announce(ex: Executor) -> None:
        if ex.backend != "local":
            link = ex.dashboard_link
            console.print(f"execution: {escape(ex.describe())}" + (f", dashboard {link}" if link else ""), highlight=False)

    with LazyExecutor(lambda: open_executor(settings), settings.backend, on_open=announce) as ex:
        yield ex


def print_map_stats(ex: Executor, start: int = 0) -> None:
    """One line per parallel map since ``start`` on a distributed backend: data moved vs compute."""
    if ex.backend == "local":
        return
    for st in ex.stats[start:]:
        retried = f", {st.retried} items resubmitted" if st.retried else ""
        console.print(
            f"  {escape(st.task)} on {st.backend}: {st.n_items} items; shared data {st.shared_bytes / 1e6:.3g} MB "
            f"to {st.workers} workers in {st.transfer_s:.3g} s; compute {st.compute_s:.3g} s{retried}",
            highlight=False,
        )


@contextmanager
def progress_bars() -> Iterator[Callable[[str, int, int], None]]:
    """A ``progress(task, done, total)`` callback drawing rich bars on stderr."""
    quiet = not sys.stderr.isatty()
    prog = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=err_console,
        transient=True,
        disable=quiet,
    )
    tasks: dict[str, int] = {}

    def update(task: str, done: int, total: int) -> None:
        if task not in tasks:
            tasks[task] = prog.add_task(task, total=total)
        prog.update(tasks[task], completed=done, total=total)

    with prog:
        yield update


def print_summary(title: str, rows: list[tuple[str, str]], footer: str = "") -> None:
    table = Table(title=title, show_header=False, title_justify="left")
    table.add_column(style="bold")
    table.add_column()
    for k, v in rows:
        table.add_row(escape(k), escape(v))
    console.print(table)
    if footer:
        console.print(escape(footer), highlight=False)
