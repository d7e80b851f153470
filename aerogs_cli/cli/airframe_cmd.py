"""``aerogs airframe -c CONFIG``: the vehicle a config designs for, checked."""

from __future__ import annotations

import typer
from rich.markup import escape
from rich.table import Table

from ..airframe import airframe
from ..airframe.report import describe
from ..core.config import load_config
from .common import ConfigOpt, DEFAULT_CONFIG, _Console, console, handle_errors


def _lim(x: float) -> str:
    return "-" if x in (float("inf"), float("-inf")) else f"{x:.4g}"


def _num(x: float) -> str:
    """4 significant digits; round-off below a nanometre or nano-unit prints as 0."""
    return f"{0.0 if abs(x) < 1e-9 else x:.4g}"


def register(app: typer.Typer) -> None:
    @app.command("airframe")
    @handle_errors
    def show_airframe(config: ConfigOpt = DEFAULT_CONFIG) -> None:
        """Print the airframe: mass, centre of mass, degrees of freedom, rotors, hover (a bad airframe exits 2)."""
        r = describe(airframe(load_config(config)))
        console.print(f"airframe: {r.kind}, n = {r.n} degrees of freedom, total mass {r.mass:.5g} kg, "
                      f"centre of mass [{', '.join(_num(c) for c in r.com)}] m (base frame, joints at 0)",
                      highlight=False, soft_wrap=True)  # fmt: skip
        dofs = Table(title="degrees of freedom", title_justify="left")
        for col in ("#", "coordinate", "unit", "low", "high", "torque limit (N m)"):
            dofs.add_column(col)
        for i, (name, unit, lo, hi, tau) in enumerate(r.dofs):
            dofs.add_row(str(i), escape(name), unit, _lim(lo), _lim(hi), "rotors" if tau is None else f"{tau:.4g}")
        # in a log or a pipe (not a terminal) rich would squeeze the tables to 80 columns and
        # cut the numbers ("0.18..."): print them at their natural width instead
        out = console if console.is_terminal else _Console(file=console.file, width=200, no_color=True)
        out.print(dofs)
        rot = Table(title="rotors (base frame; hover at rest, level, joints at 0, no payload)", title_justify="left")
        for col in ("rotor", "x (m)", "y (m)", "z (m)", "spin", "k (m)", "T min (N)", "T max (N)", "hover (N)", "margin"):
            rot.add_column(col)
        for name, x, y, z, spin, k, tmin, tmax, hov, mar in r.rotors:
            rot.add_row(escape(name), _num(x), _num(y), _num(z), spin, f"{k:.4g}", f"{tmin:.4g}", f"{tmax:.4g}",
                        f"{hov:.4g}", f"{100 * mar:.1f} %")  # fmt: skip
        out.print(rot)
        console.print(f"allocation rank {r.rank} of 4 (minimum-norm thrusts, then saturation); "
                      f"hover {'feasible' if r.hover_feasible else 'NOT feasible'}", highlight=False)  # fmt: skip
