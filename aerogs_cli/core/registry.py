"""Named plugins: one registry type for controllers, formulations, bias models, lookups.

A registry maps a name to what was registered under it.  It lives on the ground floor so
that the config models can check a name against it (``simulate.controller``,
``bound.formulation``, ...) while the plugins, on higher floors, register into it when
they are imported.  The package's front door (:mod:`aerogs_cli`) imports every plugin
home, so a registry is complete as soon as anything of ``aerogs_cli`` is imported.

A name is registered once: a second registration under a taken name is refused.

>>> SHAPES = Registry("shape")
>>> _ = SHAPES.register("disc", object())
>>> SHAPES.names()
('disc',)
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Iterator, Mapping
from typing import Any, Callable, Generic, TypeVar

from .errors import ConfigError

__all__ = ["Registry", "discover", "CONTROLLERS", "FORMULATIONS", "BIAS_MODELS", "LOOKUPS"]

T = TypeVar("T")


class Registry(Mapping, Generic[T]):
    """Things of one kind by name, in registration order (a read-only mapping).

    Parameters
    ----------
    kind : str
        What is registered, for messages (``"controller"``).
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, T] = {}

    # -- the mapping ------------------------------------------------------------------
    def __getitem__(self, name: str) -> T:
        return self._items[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self._items)})"

    # -- registering ------------------------------------------------------------------
    def register(self, name: str, item: T) -> T:
        """Add ``item`` under ``name``; returns it.

        Raises
        ------
        ValueError
            ``name`` is taken (by another item) or is not a non-empty string.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {self.kind} needs a non-empty name, got {name!r}")
        old = self._items.get(name)
        if old is not None and old is not item:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        self._items[name] = item
        return item

    def unregister(self, name: str) -> None:
        """Remove ``name`` (tests that register a toy restore the registry with this)."""
        self._items.pop(name, None)

    # -- looking up -------------------------------------------------------------------
    def names(self) -> tuple[str, ...]:
        return tuple(self._items)

    def known(self) -> str:
        """The registered names as one comma-separated string (for messages)."""
        return ", ".join(self._items)

    def lookup(self, name: str, error: Callable[[str], Exception] = ConfigError) -> T:
        """The item ``name``.

        Raises
        ------
        ConfigError (or ``error``)
            No such name; the message lists the known ones.
        """
        try:
            return self._items[str(name)]
        except KeyError:
            raise error(f"unknown {self.kind} {name!r}; known: {self.known()}") from None

    def check(self, name: Any) -> Any:
        """``name`` if registered (a pydantic validator: a ValueError names the known ones)."""
        if name not in self._items:
            raise ValueError(f"unknown {self.kind} {name!r} (one of {self.known()})")
        return name


def discover(package: str, path, skip: tuple[str, ...] = ()) -> list[str]:
    """Import every module of ``package`` (its ``__path__``) not imported yet, in name
    order, except ``skip``; returns the modules imported.  A plugin home calls this on
    itself, so each of its modules registers what it defines."""
    import sys

    done = []
    for mod in sorted(pkgutil.iter_modules(path), key=lambda m: m.name):
        name = f"{package}.{mod.name}"
        if mod.name not in skip and name not in sys.modules:
            importlib.import_module(name)
            done.append(name)
    return done


#: Controllers by name (:mod:`aerogs_cli.laws`); entries are ``ControllerEntry``.
CONTROLLERS: Registry = Registry("controller")
#: Formulations of the local uncertainty by name (:mod:`aerogs_cli.design.formulations`).
FORMULATIONS: Registry = Registry("formulation")
#: Bias models by name (:mod:`aerogs_cli.design.formulations`).
BIAS_MODELS: Registry = Registry("bias model")
#: Scheduler lookups by name (:mod:`aerogs_cli.design.lookups`).
LOOKUPS: Registry = Registry("scheduler lookup")
