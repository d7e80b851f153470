"""The ``aerogs`` command-line tool (typer).  Thin: parse, load, call, print."""

from __future__ import annotations

import signal
from typing import Annotated

import typer

from .. import stages as _stages  # noqa: F401  (registers the stages)
from .._version import __version__
from ..core.errors import Terminated
from . import airframe_cmd, export_cmd, inspect_cmd, stages, workflow

app = typer.Typer(
    name="aerogs",
    help="Design, verify and simulate a robust gain-scheduled controller for a multirotor with an arm "
    "(the paper's quadrotor, or your URDF: see aerogs airframe).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"aerogs {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """Design, verify and simulate a robust gain-scheduled controller for a multirotor with an arm
    (the paper's quadrotor, or your URDF: see aerogs airframe)."""


stages.register(app)
workflow.register(app)
inspect_cmd.register(app)
export_cmd.register(app)
airframe_cmd.register(app)


def _terminate(signum, frame) -> None:
    raise Terminated()


def main() -> None:
    # SIGTERM (``timeout``, a service manager) like Ctrl-C: the stage unwinds, its
    # temporary files are removed, one line, exit 143 (the default action left a
    # half-written .tmp and said nothing)
    signal.signal(signal.SIGTERM, _terminate)
    app()


__all__ = ["app", "main"]
