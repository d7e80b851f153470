"""``aerogs export``: a finished design as a C99 flight-code folder and JSON tables.

The design folder alone defines the flight code: ``--design DIR`` names it.  ``-c CONFIG
[--artifacts DIR]`` names it too (``artifacts/<config stem>/`` by default), and is
refused when the config is not the one the design was made with.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ..core.errors import InputError
from ..laws.registry import exportable
from .common import DEFAULT_CONFIG, ArtifactsOpt, handle_errors, print_summary, warn

AllowUncertifiedOpt = Annotated[
    bool,
    typer.Option("--allow-uncertified", help="Accept a design that is not validated, was edited after its validation, or "
                 "failed it (never one whose artifacts do not belong together); the flight code then builds only with "
                 "-DAEROGS_ACK_UNCERTIFIED."),
]  # fmt: skip


def _kb(n: int) -> str:
    return f"{n / 1024:.1f} KB"


def register(app: typer.Typer) -> None:
    @app.command("export")
    @handle_errors
    def export_cmd(
        design: Annotated[Optional[Path], typer.Option("--design", help="The finished design folder to export.")] = None,
        config: Annotated[
            Optional[Path],
            typer.Option("--config", "-c", help="Instead of --design: the design's config (its folder is --artifacts, "
                         f"default artifacts/<stem>/; refused if the design was made with another) [default: {DEFAULT_CONFIG} "
                         "without --design]."),
        ] = None,  # fmt: skip
        artifacts: ArtifactsOpt = None,
        out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Output folder, replaced as a whole [default: <design>/export/].")] = None,
        controller: Annotated[str, typer.Option("--controller", help=" | ".join(exportable()) + " (a law with C tables).")] = "scheduled",
        allow_uncertified: AllowUncertifiedOpt = False,
        target: Annotated[Optional[str], typer.Option("--target", help="Also cross-compile for this flight computer (cortex-m7) and check it in an emulator against x86.")] = None,
        every: Annotated[int, typer.Option("--every", min=1, help="With --target: step every N-th state of simulation.h5.")] = 10,
    ) -> None:
        """Export the online law as C99 (aerogs.h, aerogs.c, example.c) and JSON tables; print every table's size.

        With --target cortex-m7: build it with arm-none-eabi-gcc in float and double and
        count the instructions of each step in an emulator (docs/flight-code-target.md)."""
        from ..flight.target import TARGET

        if target is not None and target != TARGET:
            raise InputError(f"--target: {target!r} is not a known flight computer (one of: {TARGET})")
        from ..design.folder import load_design
        from ..flight.export import ACK_MACRO, export_design
        from .common import load

        if design is not None and (config is not None or artifacts is not None):
            raise InputError("--design names the design and -c/--artifacts name it another way: give one of them")
        if design is None:
            cfg, folder, _ = load(config if config is not None else DEFAULT_CONFIG, artifacts)
        d = load_design(design if design is not None else folder, allow_uncertified=allow_uncertified)
        if design is None:
            from ..pipeline.design_config import refuse_other_config

            again = f"aerogs export --design {d.folder}" + (f" --out {out}" if out is not None else "")
            refuse_other_config(cfg, config if config is not None else DEFAULT_CONFIG, d, again)
        if d.uncertified:
            warn(f"{d.uncertified}; exporting it anyway (--allow-uncertified): the code is marked not certified and builds only with -D{ACK_MACRO}")
        if target is not None:
            _target(d, out, controller, target, every)
            return
        res = export_design(d, out, controller=controller)
        rows = [(f"table {t.name} {'x'.join(map(str, t.shape))} ({t.ctype})", f"{t.bytes_double} B double / {t.bytes_float} B float")
                for t in res.tables]  # fmt: skip
        rows.append(("tables, total", f"{_kb(res.total_double)} double / {_kb(res.total_float)} float"))
        rows.append(("aerogs_state per vehicle (this host)", f"{res.state_bytes['double']} B double / {res.state_bytes['float']} B float"))
        rows.append(("capacities", ", ".join(f"{k} = {v}" for k, v in res.capacities.items())))
        rows.append(("design", f"{d.folder} ({'certified' if not d.uncertified else 'NOT certified'})"))
        print_summary("export", rows, f"wrote {res.folder}: " + ", ".join(p.name for p in res.files))


def _target(d, out, controller: str, target: str, every: int) -> None:
    from ..flight.target import TARGET
    from ..flight.target_check import TOLERANCE, export_target

    rep = export_target(d, out, controller=controller, every=every)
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
    print_summary("export --target", rows, f"{TARGET} builds in {rep.export.folder / TARGET}; states: {rep.states}")
