"""Shared pieces of the command-line layer: options, error mapping, progress, output."""

from __future__ import annotations

import functools
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Callable, Iterator, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from ..core.config import Config, load_config
from ..core.errors import AerogsError, InputError, InternalError, Terminated, os_error_message, shorten
from ..execution import Executor, LazyExecutor, check_settings, open_executor, resolve_settings
from ..pipeline import default_artifacts_dir

class _Console(Console):
    """A console that drops its output once its pipe is closed (``aerogs run | head -5``)
    instead of exiting: the work goes on to the end and writes every artifact, and the
    exit code is the work's (rich's default raises SystemExit(1) mid-run, as if a design
    check had failed)."""

    def on_broken_pipe(self) -> None:
        self.quiet = True
        stream = sys.stderr if self.stderr else sys.stdout
        try:  # later writes by anyone (print, the final flush at exit) go nowhere, quietly
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):  # no file descriptor (a test runner's buffer)
            pass


console = _Console()
err_console = _Console(stderr=True)

DEFAULT_CONFIG = Path("configs/paper.toml")

#: Seconds between progress lines when stderr is not a terminal (a log file, CI);
#: the environment variable ``AEROGS_PROGRESS_INTERVAL`` overrides it.
PROGRESS_INTERVAL = 15.0

ConfigOpt = Annotated[Path, typer.Option("--config", "-c", help="TOML config file.", show_default=True)]
ArtifactsOpt = Annotated[
    Optional[Path],
    typer.Option("--artifacts", help="Artifacts folder (default: artifacts/<config file stem>/).", show_default=False),
]
AllowStaleOpt = Annotated[
    bool,
    typer.Option("--allow-stale", help="Run even if an input artifact is stale for this config (else exit 2)."),
]
BackendOpt = Annotated[
    Optional[str], typer.Option("--backend", help="local | dask: where parallel work runs (default: the config's execution.backend).")
]
SchedulerOpt = Annotated[
    Optional[str],
    typer.Option("--scheduler", help="Dask scheduler address tcp://host:8786 or tls://host:8786 (selects --backend dask; "
                 "default: $AEROGS_SCHEDULER, then the config's execution.address)."),
]  # fmt: skip


#: Longest run of non-blank characters an error line prints whole: any path fits, a pasted
#: 100,000-character value does not (config values are cut to 60 where they are named).
ERROR_RUN_CHARS = 400


def _error_line(text: str) -> None:
    err_console.print(f"[bold red]error:[/] {escape(shorten(text, ERROR_RUN_CHARS))}", highlight=False, soft_wrap=True)


def handle_errors(fn: Callable) -> Callable:
    """Map errors to exit codes with a one-line message on stderr, never a traceback.

    Library errors carry their exit code (1 a failed design check, 2 bad input, 3 a bug
    the library noticed: :class:`~aerogs_cli.core.errors.InternalError`); an operating-system
    error the library did not anticipate is bad input too (2), named by its path;
    anything else is a bug (exit 3; ``AEROGS_DEBUG=1`` shows the traceback).
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except InternalError as exc:  # a bug the library noticed (a stage breaking its contract)
            if os.environ.get("AEROGS_DEBUG"):
                raise
            _error_line(f"internal error ({type(exc).__name__}: {exc}); please report it (AEROGS_DEBUG=1 shows the traceback)")
            raise typer.Exit(exc.exit_code) from None
        except AerogsError as exc:
            _error_line(str(exc))
            raise typer.Exit(exc.exit_code) from None
        except Terminated:
            err_console.print("terminated")
            raise typer.Exit(Terminated.exit_code) from None
        except KeyboardInterrupt:
            err_console.print("interrupted")
            raise typer.Exit(130) from None
        except (typer.Exit, typer.Abort, SystemExit):
            raise
        except OSError as exc:
            _error_line(os_error_message(exc))
            raise typer.Exit(2) from None
        except MemoryError:
            _error_line("out of memory: reduce the sizes in the config (see the resource limits in docs/pipeline.md)")
            raise typer.Exit(2) from None
        except Exception as exc:  # a bug: still one line, but say so
            if os.environ.get("AEROGS_DEBUG"):
                raise
            msg = str(exc).splitlines()[0] if str(exc) else ""
            _error_line(f"internal error ({type(exc).__name__}: {msg}); please report it (AEROGS_DEBUG=1 shows the traceback)")
            raise typer.Exit(3) from None

    return wrapper


def load(config: Path, artifacts: Optional[Path]) -> tuple[Config, Path, str]:
    """The config, the artifacts folder (absolute) and the ``-c ... --artifacts ...`` hint
    (both always named, so that a hint is a complete command)."""
    cfg = load_config(config)
    folder = artifacts if artifacts is not None else default_artifacts_dir(config)
    hint = f" -c {config} --artifacts {folder}"
    return cfg, Path(os.path.abspath(folder)), hint


def apply_overrides(cfg: Config, overrides: dict) -> Config:
    """A config with some values replaced, validated like a file (ConfigError on bad values)."""
    from pydantic import ValidationError

    from ..core.config import validation_message
    from ..core.errors import ConfigError

    data = cfg.model_dump()
    for section, values in overrides.items():
        data[section].update(values)
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"invalid option: {validation_message(exc)}") from None


class _Lines:
    """Progress as plain lines on stderr, at most one per task every ``interval`` seconds
    (and when a task completes): for logs, where a bar would be silence."""

    def __init__(self, interval: float):
        self.interval = interval
        self.t0: dict[str, float] = {}
        self.last: dict[str, float] = {}

    def __call__(self, task: str, done: int, total: int) -> None:
        now = time.monotonic()
        self.t0.setdefault(task, now)
        finished = total > 0 and done >= total
        due = now - self.last.get(task, self.t0[task]) >= self.interval
        # a task that finishes within one interval says nothing (its summary follows)
        if not (due or (finished and task in self.last)):
            return
        self.last[task] = now
        pct = f" ({100 * done / total:.0f} %)" if total > 0 else ""
        elapsed = now - self.t0[task]
        print(f"  {task}: {done}/{total}{pct}, {elapsed:.0f} s", file=sys.stderr, flush=True)


@contextmanager
def executor_for(cfg: Config, backend: Optional[str] = None, scheduler: Optional[str] = None) -> Iterator[Executor]:
    """The executor of ``cfg``'s ``[execution]`` section with the command-line overrides,
    for the command's duration.  It opens at the first parallel map; a Dask backend is
    then announced on stdout (with its dashboard link when one is up)."""
    if backend is not None and backend not in ("local", "dask"):
        raise InputError(f"--backend: expected local or dask, got {backend!r}")
    settings = resolve_settings(cfg.execution, backend=backend, scheduler=scheduler)
    check_settings(settings)  # a missing extra, a refused address or TLS file: before any stage runs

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
    """A ``progress(task, done, total)`` callback.

    On a terminal: rich bars drawn by the same console as the summaries, so that a
    summary is printed above the bars and never overwritten by them.  Otherwise: a
    plain line every :data:`PROGRESS_INTERVAL` seconds per task.
    """
    if not err_console.is_terminal:
        try:
            interval = float(os.environ.get("AEROGS_PROGRESS_INTERVAL", PROGRESS_INTERVAL))
        except ValueError:
            interval = PROGRESS_INTERVAL
        yield _Lines(interval)
        return
    live_console = console if console.is_terminal else err_console
    prog = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=live_console,
        transient=True,
    )
    tasks: dict[str, int] = {}

    def update(task: str, done: int, total: int) -> None:
        if task not in tasks:
            tasks[task] = prog.add_task(task, total=total)
        prog.update(tasks[task], completed=done, total=total)

    global _live_console
    with prog:
        _live_console = live_console
        try:
            yield update
        finally:
            _live_console = None


def _longest_word(cell: str) -> int:
    """Width of the longest run without a space in a cell of rich markup."""
    from rich.text import Text

    return max((len(w) for w in Text.from_markup(cell).plain.split()), default=0)


def print_rows(title: str, rows: list[tuple[str, ...]], headers: tuple[str, ...] | None = None,
               styles: tuple[str | None, ...] = ()) -> None:  # fmt: skip
    """A table of rich-markup cells whose numbers and paths are never split.

    Each column is at least as wide as its longest word, so that cells wrap between words
    only.  When the terminal is too narrow for that, each row is printed as its first
    cell followed by the others on indented lines (wrapped between words, by the header
    when there is one); a line with a word wider than the terminal (a long path) is
    written whole, for the terminal to wrap.
    """
    ncol = len(rows[0]) if rows else len(headers or ())
    widths = [max([_longest_word(r[j]) for r in rows] + ([_longest_word(headers[j])] if headers else [0]))
              for j in range(ncol)]  # fmt: skip
    style = list(styles) + [None] * (ncol - len(styles))
    if sum(widths) + 3 * ncol + 1 <= console.width:
        table = Table(title=title, show_header=headers is not None, title_justify="left")
        for j in range(ncol):
            table.add_column(headers[j] if headers else "", style=style[j], min_width=widths[j], overflow="fold")
        for r in rows:
            table.add_row(*r)
        console.print(table)
        return
    console.print(f"[italic]{escape(title)}[/]", highlight=False)
    for r in rows:
        console.print(f"[bold]{r[0]}[/]", highlight=False)
        for j in range(1, ncol):
            if r[j]:
                line = f"  {escape(f'{headers[j]}: ' if headers else '')}{r[j]}"
                # a word wider than the terminal is left to the terminal to wrap, whole
                console.print(line, highlight=False, soft_wrap=_longest_word(line) > console.width - 2)


def print_summary(title: str, rows: list[tuple[str, str]], footer: str = "") -> None:
    print_rows(title, [(escape(k), escape(v)) for k, v in rows], styles=("bold",))
    if footer:
        console.print(escape(footer), highlight=False, soft_wrap=True)


#: The console that draws the progress bars while they are shown (on a terminal).
_live_console: Console | None = None


def warn(text: str) -> None:
    """A warning on stderr (one line).

    While progress bars are drawn on the terminal it is printed by their console, above
    them: rich writes another console's text straight to the terminal, where it would be
    glued to the bars' last line and overwritten by their next refresh.
    """
    (_live_console or err_console).print(f"[bold yellow]warning:[/] {escape(text)}", highlight=False, soft_wrap=True)
