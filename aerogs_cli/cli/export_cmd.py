"""``aerogs export``: a finished design as a C99 flight-code folder and JSON tables."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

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
        controller: Annotated[str, typer.Option("--controller", help="scheduled | hard-switch | global.")] = "scheduled",
        target: Annotated[Optional[str], typer.Option("--target", help="Also cross-compile for this flight computer (cortex-m7) and check it in an emulator against x86.")] = None,
        every: Annotated[int, typer.Option("--every", min=1, help="With --target: step every N-th state of simulation.h5.")] = 10,
    ) -> None:
        """Export the online law as C99 (aerogs.h, aerogs.c, example.c) and JSON tables; print every table's size.

        With --target cortex-m7: build it with arm-none-eabi-gcc in float and double and
        count the instructions of each step in an emulator (docs/flight-code-target.md)."""
        from ..flight.export import export_design

        cfg, folder, _ = load(config, artifacts)
        dest = out if out is not None else folder / "export"
        if target is not None:
            _target(cfg, folder, dest, controller, target, every)
            return
        res = export_design(cfg, folder, dest, controller=controller)
        rows = [(f"table {t.name} {'x'.join(map(str, t.shape))} ({t.ctype})", f"{t.bytes_double} B double / {t.bytes_float} B float")
                for t in res.tables]  # fmt: skip
        rows.append(("tables, total", f"{_kb(res.total_double)} double / {_kb(res.total_float)} float"))
        rows.append(("aerogs_state per vehicle (this host)", f"{res.state_bytes['double']} B double / {res.state_bytes['float']} B float"))
        rows.append(("capacities", ", ".join(f"{k} = {v}" for k, v in res.capacities.items())))
        print_summary("export", rows, f"wrote {dest}: " + ", ".join(p.name for p in res.files))


def _target(cfg, folder: Path, dest: Path, controller: str, target: str, every: int) -> None:
    from ..flight.target import TARGET
    from ..flight.target_check import TOLERANCE, export_target
    from ..core.errors import InputError

    if target != TARGET:
        raise InputError(f"--target: {target!r} is not a known flight computer (one of: {TARGET})")
    rep = export_target(cfg, folder, dest, controller=controller, every=every)
    rows = []
    for prec, run in rep.runs.items():
        b = run.build
        ins, lk = run.stats(), run.stats("lookup")
        rows += [
            (f"{prec}: instructions per step (median / p99 / max)", " / ".join(f"{v:,}" for v in ins)),
            (f"{prec}: of which lookup", " / ".join(f"{v:,}" for v in lk)),
            (f"{prec}: stack measured / static worst case", f"{int(run.stack.max())} B / {b.static_stack} B"),
            (f"{prec}: flash / RAM (static) / tables", f"{_kb(b.flash)} / {_kb(b.ram)} / {_kb(b.tables_bytes)}"),
            (f"{prec}: vs x86 (largest relative command difference)", f"{run.max_error:.2g} (tolerance {TOLERANCE[prec]:g})"),
        ]
    print_summary("export --target", rows, f"{TARGET} builds in {dest / TARGET}; states: {rep.states}")
