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
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from ..config import Config, load_config
from ..errors import AerogsError
from ..pipeline import default_artifacts_dir

console = Console()
err_console = Console(stderr=True)

DEFAULT_CONFIG = Path("configs/paper.toml")

ConfigOpt = Annotated[Path, typer.Option("--config", "-c", help="TOML config file.")]
ArtifactsOpt = Annotated[
    Optional[Path], typer.Option("--artifacts", help="Artifacts folder [default: artifacts/<config stem>/].")
]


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
def progress_bars() -> Iterator[Callable[[str, int, int], None]]:
    """A ``progress(task, done, total)`` callback drawing rich bars on stderr."""
    quiet = not sys.stderr.isatty()
    prog = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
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
