"""The controllers by name: one registry that the config, the CLI and the benchmarks read.

A controller is a builder registered under a name.  The builder gets the finished
design (:class:`aerogs_cli.design.folder.Design`; None for a law that needs none, such as
computed torque) and the config of the run (flight-time choices only: ``[scheduler]``,
``[simulate]``, ``[model]``) and returns a
:class:`BuiltController` whose law is a
:class:`~aerogs_cli.design.online.ControlLaw`.

Adding a controller is one module of :mod:`aerogs_cli.laws` that calls
:func:`register_controller` (every module there is imported with this one), plus its
test; the names ``simulate.controller`` and ``simulate.compare`` accept, the CLI's
``--controller`` help and ``benchmarks/controllers.py`` are the registry's keys.

>>> @register_controller("scaled-ct", "computed torque, gains scaled", needs_design=False)  # doctest: +SKIP
... def _scaled(design, cfg):
...     return BuiltController("scaled-ct", MyLaw(cfg.model), 0, "my note")

The names live in :data:`aerogs_cli.core.registry.CONTROLLERS` (the ground floor), so
that the config checks ``simulate.controller`` against them without importing a law;
this module holds what an entry is and how one is registered and built.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from ..core.errors import InputError
from ..core.registry import CONTROLLERS

if TYPE_CHECKING:
    from ..core.config import Config
    from ..design.folder import Design

__all__ = ["BuiltController", "ControllerEntry", "ENGINE_NAMES", "register_controller", "controller_names",
           "engine_for", "exportable"]


@dataclass(frozen=True)
class BuiltController:
    """A control law built by name.

    Attributes
    ----------
    name : str
    controller : object
        The law (``batch(q, qd, q_des, qd_des, qdd_des, payload) -> Command``).
    k : int
        Clusters blended per step (0 for computed torque).
    note : str
        One line for the summary.
    T : float or None
        Derivative filter time constant the law was designed with, s (``gains.h5``);
        None for a law built without a design.
    """

    name: str
    controller: object
    k: int
    note: str
    T: float | None = None


Builder = Callable[["Design | None", "Config"], "BuiltController"]


@dataclass(frozen=True)
class ControllerEntry:
    """A registered controller.

    Attributes
    ----------
    name : str
    build : callable
        ``build(design, cfg) -> BuiltController``; ``design`` is None when
        ``needs_design`` is false and no design is at hand.
    help : str
        One line for the CLI and the reports.
    needs_design : bool
        The law is made from a design's artifacts.
    switching : bool
        Cluster switches apply to it (they do not to one global model or to computed
        torque, whose comparison rows show "-").
    engines : tuple of str
        The engines of ``[simulate] engine`` it runs on: ``"python"`` always, and
        ``"compiled"`` when the C closed loop implements the law.  A law without the
        compiled engine flies on the Python one, and ``simulation.h5`` records the engine
        that ran (``engine``).
    c_tables : bool
        The law has C tables (:func:`aerogs_cli.flight.tables.law_tables`):
        ``aerogs export`` accepts it.
    """

    name: str
    build: Builder
    help: str
    needs_design: bool = True
    switching: bool = True
    engines: tuple[str, ...] = ("python",)
    c_tables: bool = False

    def __call__(self, design: "Design | None", cfg: "Config") -> "BuiltController":
        """The law built (what :meth:`aerogs_cli.design.folder.Design.controller` calls).

        Raises
        ------
        InputError
            A design-made law without a design.
        """
        if self.needs_design and design is None:
            raise InputError(f"controller {self.name!r} is made from a design: give the design's artifacts")
        return self.build(design, cfg)


#: The values of ``[simulate] engine`` a law may declare (``python`` is the simulator's
#: own loop; the others are in :data:`aerogs_cli.simulation.simulator.ENGINES`).
ENGINE_NAMES = ("compiled", "python")


def register_controller(name: str, help: str, *, needs_design: bool = True, switching: bool = True,
                        engines: tuple[str, ...] = ("python",), c_tables: bool = False):  # fmt: skip
    """Decorator: register ``build(design, cfg) -> BuiltController`` under ``name``.

    ``engines`` and ``c_tables`` declare what the law supports (see
    :class:`ControllerEntry`); a plugin declares the Python engine only unless the C code
    implements it.

    Raises
    ------
    ValueError
        ``name`` is already registered, or an unknown engine.
    """
    unknown = [e for e in engines if e not in ENGINE_NAMES]
    if unknown or "python" not in engines:
        raise ValueError(f"controller {name!r}: engines must include 'python' and be among {ENGINE_NAMES} (got {engines})")

    def deco(build: Builder) -> Builder:
        CONTROLLERS.register(name, ControllerEntry(name, build, help, needs_design, switching, tuple(engines), c_tables))
        return build

    return deco


def engine_for(name: str, requested: str) -> str:
    """The engine controller ``name`` flies on when ``requested`` is asked for."""
    return requested if requested in CONTROLLERS[name].engines else "python"


def exportable() -> tuple[str, ...]:
    """The controllers ``aerogs export`` accepts (those with C tables)."""
    return tuple(n for n, e in CONTROLLERS.items() if e.c_tables)


def controller_names() -> tuple[str, ...]:
    """The registered names, in registration order."""
    return tuple(CONTROLLERS)

