"""``aerogs export``: a finished design as a C99 flight-code folder and JSON tables."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ..laws.registry import exportable
from .common import ArtifactsOpt, ConfigOpt, DEFAULT_CONFIG, handle_errors, load, print_summary


def _kb(n: int) -> str:
    return f"{n / 1024:.1f} KB"


def register(app: typer.Typer) -> None:
    @app.command("export")
    @handle_errors
    def export_cmd(
        config: ConfigOpt = DEFAULT_CONFIG,
        artifacts: ArtifactsOpt = None,
        out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Output folder [default: <artifacts>/export/].")] = None,
        controller: Annotated[str, typer.Option("--controller", help=" | ".join(exportable()) + " (a law with C tables).")] = "scheduled",
    ) -> None:
        """Export the online law as C99 (aerogs.h, aerogs.c, example.c) and JSON tables; print every table's size."""
        from ..flight.export import export_design

        cfg, folder, _ = load(config, artifacts)
        dest = out if out is not None else folder / "export"
        res = export_design(cfg, folder, dest, controller=controller)
        rows = [(f"table {t.name} {'x'.join(map(str, t.shape))} ({t.ctype})", f"{t.bytes_double} B double / {t.bytes_float} B float")
                for t in res.tables]  # fmt: skip
        rows.append(("tables, total", f"{_kb(res.total_double)} double / {_kb(res.total_float)} float"))
        rows.append(("aerogs_state per vehicle (this host)", f"{res.state_bytes['double']} B double / {res.state_bytes['float']} B float"))
        rows.append(("capacities", ", ".join(f"{k} = {v}" for k, v in res.capacities.items())))
        print_summary("export", rows, f"wrote {dest}: " + ", ".join(p.name for p in res.files))
