"""The controllers by name: one registry that the config, the CLI and the benchmarks read.

A controller is a builder registered under a name.  The builder gets the finished
design (:class:`aerogs_cli.design.folder.Design`; None for a law that needs none, such as
computed torque) and the config of the run (flight-time choices only: ``[scheduler]``,
``[simulate]``, ``[model]``) and returns a
:class:`~aerogs_cli.laws.factory.BuiltController` whose law is a
:class:`~aerogs_cli.laws.base.ControlLaw`.

Adding a controller is one module of :mod:`aerogs_cli.laws` that calls
:func:`register_controller` (every module there is imported with this one), plus its
test; the names ``simulate.controller`` and ``simulate.compare`` accept, the CLI's
``--controller`` help and ``benchmarks/controllers.py`` are the registry's keys.

>>> @register_controller("scaled-ct", "computed torque, gains scaled", needs_design=False)  # doctest: +SKIP
... def _scaled(design, cfg):
...     return BuiltController("scaled-ct", MyLaw(cfg.model), 0, "my note")

This module sits outside :mod:`aerogs_cli.control` and imports nothing heavy (the
built-in builders import their modules when called), so that the config can check
names against it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from ..core.errors import InputError

if TYPE_CHECKING:
    from ..core.config import Config
    from .factory import BuiltController
    from ..design.folder import Design

__all__ = ["CONTROLLERS", "ControllerEntry", "ENGINES", "register_controller", "controller_names", "check_controller_name",
           "build", "discover_controllers", "engine_for", "exportable"]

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
        return self.build(design, cfg)


#: Every controller by name, in registration order (the built-ins first).
CONTROLLERS: dict[str, ControllerEntry] = {}


#: The engines of ``[simulate] engine``.
ENGINES = ("compiled", "python")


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
    unknown = [e for e in engines if e not in ENGINES]
    if unknown or "python" not in engines:
        raise ValueError(f"controller {name!r}: engines must include 'python' and be among {ENGINES} (got {engines})")

    def deco(build: Builder) -> Builder:
        if name in CONTROLLERS:
            raise ValueError(f"controller {name!r} is already registered")
        CONTROLLERS[name] = ControllerEntry(name, build, help, needs_design, switching, tuple(engines), c_tables)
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


def check_controller_name(name: str) -> str:
    """``name`` if registered (the config's validator).

    Raises
    ------
    ValueError
        An unregistered name (pydantic reports it as a validation error).
    """
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r} (one of {', '.join(CONTROLLERS)})")
    return name


def build(name: str, design: "Design | None", cfg: "Config") -> "BuiltController":
    """Build the controller ``name``.

    Raises
    ------
    InputError
        An unknown name, or a design-made controller without a design.
    """
    entry = CONTROLLERS.get(name)
    if entry is None:
        raise InputError(f"unknown controller {name!r} (one of {', '.join(CONTROLLERS)})")
    if entry.needs_design and design is None:
        raise InputError(f"controller {name!r} is made from a design: give the design's artifacts")
    return entry.build(design, cfg)


# -- the built-ins ---------------------------------------------------------------------


@register_controller("scheduled", "the k nearest clusters blended (paper)", engines=ENGINES, c_tables=True)
def _scheduled(design, cfg):
    from .factory import scheduled_law

    return scheduled_law(design, cfg, k=cfg.scheduler.k_neighbors)


@register_controller("hard-switch", "the nearest cluster only", engines=ENGINES, c_tables=True)
def _hard_switch(design, cfg):
    from .factory import scheduled_law

    return scheduled_law(design, cfg, k=1, name="hard-switch")


@register_controller("global", "one model (K = 1) for the whole envelope, tuned like a cluster", switching=False,
                     engines=ENGINES, c_tables=True)
def _global(design, cfg):
    from .factory import global_law

    return global_law(design, cfg)


@register_controller("computed-torque", "exact M and N online, uniform gains", needs_design=False, switching=False,
                     engines=ENGINES)
def _computed_torque(design, cfg):
    from .factory import computed_torque

    return computed_torque(cfg, None if design is None else design.T)


@register_controller("scheduled-c", "the scheduled design's exported C step (software in the loop)", engines=ENGINES)
def _scheduled_c(design, cfg):
    from ..flight.sil import SoftwareInTheLoop
    from .factory import BuiltController, scheduled_law

    bc = scheduled_law(design, cfg, k=cfg.scheduler.k_neighbors, name="scheduled-c")
    return BuiltController("scheduled-c", SoftwareInTheLoop(bc.controller), bc.k, bc.note + ", exported C step", bc.T)


# -- plugins -----------------------------------------------------------------------------


#: The modules of :mod:`aerogs_cli.laws` that are not plugins (the laws, the registry, the builders).
_NOT_PLUGINS = ("base", "factory", "registry")


def discover_controllers() -> list[str]:
    """Import every module of :mod:`aerogs_cli.laws` not imported yet (each registers its
    controller); returns the modules imported, in name order."""
    import importlib
    import pkgutil
    import sys

    from .. import laws

    done = []
    for mod in sorted(pkgutil.iter_modules(laws.__path__), key=lambda m: m.name):
        name = f"{laws.__name__}.{mod.name}"
        if mod.name not in _NOT_PLUGINS and name not in sys.modules:
            importlib.import_module(name)
            done.append(name)
    return done


discover_controllers()
