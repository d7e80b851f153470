"""The ``aerogs`` command-line tool (typer).  Thin: parse, load, call, print."""

from __future__ import annotations

import typer

from .. import stages as _stages  # noqa: F401  (registers the stages)
from . import export_cmd, inspect_cmd, stages, workflow

app = typer.Typer(
    name="aerogs",
    help="Design, verify and simulate a robust gain-scheduled controller for a quadrotor with a 2-DOF arm.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
stages.register(app)
workflow.register(app)
inspect_cmd.register(app)
export_cmd.register(app)


def main() -> None:
    app()


__all__ = ["app", "main"]
