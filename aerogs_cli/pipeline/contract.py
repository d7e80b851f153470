"""The stage contract's config side: the paths a stage declares, and the read-only view
of the config through which its builder reads them.

A stage declares the config it reads as *paths*: a whole section (``"tune"``) or a
single value (``"bound.bias"``, ``"scenario.eps1"``), spelled with the attributes of
:class:`aerogs_cli.core.config.Config` (``validation`` for the TOML table ``[validate]``).
Its builder sees the config through :class:`ConfigView`, which refuses the rest.
"""

from __future__ import annotations

import types
import typing

from pydantic import BaseModel

from ..core.config import Config
from ..core.errors import ConfigWriteError, UndeclaredRead

__all__ = ["EXECUTION", "ConfigView", "config_view", "config_path_error", "covers"]

#: The section that never affects results (where work runs); every stage may read it.
EXECUTION = "execution"


def _models(annotation) -> list[type[BaseModel]]:
    """The pydantic models a field annotation can hold (through Optional, unions, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _models(typing.get_args(annotation)[0])
    if origin is typing.Union or origin is types.UnionType:
        return [m for a in typing.get_args(annotation) for m in _models(a)]
    return []


def config_path_error(path: str) -> str:
    """Why ``path`` does not name a section or value of :class:`Config` ("" when it does)."""
    parts = path.split(".")
    if not all(parts):
        return f"{path!r} is not a dotted config path"
    models: list[type[BaseModel]] = [Config]
    for i, part in enumerate(parts):
        fields = [m.model_fields[part] for m in models if part in m.model_fields]
        if not fields:
            where = ".".join(parts[:i]) or "the config"
            return f"{path!r}: {where} has no field {part!r}"
        models = [m for f in fields for m in _models(f.annotation)]
        if i < len(parts) - 1 and not models:
            return f"{path!r}: {'.'.join(parts[: i + 1])} is a value, not a section"
    return ""


def covers(declared: str, path: str) -> bool:
    """Whether the declared path ``declared`` includes ``path`` (itself or a field inside it)."""
    return path == declared or path.startswith(declared + ".")


# --------------------------------------------------------------------------------------
# the config a builder sees: read-only, and only what its stage declares
# --------------------------------------------------------------------------------------

#: Pydantic attributes that describe a section's schema, not its values: readable on a view.
_SCHEMA_ATTRS = frozenset({"model_fields", "model_computed_fields", "model_config"})


def _what(path: str) -> str:
    from ..core.config import toml_name

    return f"config value {toml_name(path)}" if "." in path else f"config section [{toml_name(path)}]"


class ConfigView:
    """A stage's read-only view of a :class:`Config` (or of one of its sections).

    Reading a field gives its value when the stage declares it (in ``sections`` or
    ``ignore``) or when it lies inside a declared section; a wholly declared section
    is the real frozen pydantic model, so that library functions take it as it is.  A
    section of which only some values are declared is another view that exposes those
    values only (and :meth:`model_copy`, whose updated fields become readable: the stage
    set them).  ``[execution]`` is always readable.  Anything else raises
    :class:`~aerogs_cli.core.errors.UndeclaredRead`, naming the stage and the field; every
    write raises :class:`~aerogs_cli.core.errors.ConfigWriteError`.

    Parameters
    ----------
    obj : pydantic model
        The config (``prefix == ""``) or the section at ``prefix``.
    stage : str
    prefix : str
        Dotted path of ``obj`` in the config.
    allowed : frozenset of str
        Readable paths (declared ones, ``execution``, fields the stage set itself).
    declared : frozenset of str
        The stage's ``sections`` and ``ignore``: reads of these are recorded.
    reads : set of str, optional
        Collects the declared paths read through this view and the views it hands out.
    """

    __slots__ = ("_obj", "_stage", "_prefix", "_allowed", "_declared", "_reads")

    def __init__(self, obj, stage: str, prefix: str, allowed: frozenset, declared: frozenset, reads: set | None = None):
        for name, value in (("_obj", obj), ("_stage", stage), ("_prefix", prefix), ("_allowed", frozenset(allowed)),
                            ("_declared", frozenset(declared)), ("_reads", reads)):  # fmt: skip
            object.__setattr__(self, name, value)

    def _path(self, name: str) -> str:
        return f"{self._prefix}.{name}" if self._prefix else name

    def __getattr__(self, name: str):
        if name.startswith("_"):  # copy, pickle and IPython probe dunders and privates
            raise AttributeError(name)
        obj, path = self._obj, self._path(name)
        if name not in type(obj).model_fields:
            if name == "model_copy" and self._prefix:
                return self._model_copy
            if name in _SCHEMA_ATTRS:
                return getattr(type(obj), name)
            if hasattr(obj, name):  # model_dump, model_dump_json, ...: every field at once
                raise UndeclaredRead(
                    f"stage {self._stage!r} read {_what(self._prefix) if self._prefix else 'the whole config'} "
                    f"through .{name}, which reads values it does not declare", self._stage, path)  # fmt: skip
            raise AttributeError(f"{type(obj).__name__!r} object has no attribute {name!r}")
        value = getattr(obj, name)
        if path in self._allowed:
            if path in self._declared and self._reads is not None:
                self._reads.add(path)
            return value
        if any(a.startswith(path + ".") for a in self._allowed):
            return ConfigView(value, self._stage, path, self._allowed, self._declared, self._reads)
        raise UndeclaredRead(
            f"stage {self._stage!r} read {_what(path)}, which it does not declare: add it to the stage's "
            f"StageSpec sections (or ignore, if it never changes the result), or do not read it",
            self._stage, path,
        )  # fmt: skip

    def _model_copy(self, update: dict | None = None, deep: bool = False) -> "ConfigView":
        """A view of a copy of this section with ``update`` applied (those fields readable)."""
        new = self._obj.model_copy(update=update, deep=deep)
        mine = {self._path(k) for k in (update or {})}
        return ConfigView(new, self._stage, self._prefix, self._allowed | mine, self._declared, self._reads)

    def __setattr__(self, name: str, value) -> None:
        raise ConfigWriteError(
            f"stage {self._stage!r} wrote {_what(self._path(name))}: the config a stage sees is read-only",
            self._stage, self._path(name),
        )  # fmt: skip

    def __delattr__(self, name: str) -> None:
        self.__setattr__(name, None)

    def __reduce__(self):
        # to worker processes: the same view, without the parent's record of reads
        return (ConfigView, (self._obj, self._stage, self._prefix, self._allowed, self._declared, None))

    def __dir__(self):
        names = type(self._obj).model_fields
        return sorted(n for n in names if any(covers(a, self._path(n)) or a.startswith(self._path(n) + ".")
                                              for a in self._allowed))  # fmt: skip

    def __repr__(self) -> str:
        where = f"[{self._prefix}]" if self._prefix else "config"
        return f"<{where} as stage {self._stage!r} sees it: {', '.join(sorted(self._allowed))}>"


def config_view(cfg, stage: str, sections: tuple[str, ...], ignore: tuple[str, ...] = (), reads: set | None = None):
    """The view of ``cfg`` a stage that declares ``sections`` and ``ignore`` reads through.

    ``cfg`` may be a view already (its config is taken)."""
    if isinstance(cfg, ConfigView):
        if cfg._prefix:
            raise TypeError("config_view needs the whole config, not a section's view")
        cfg = cfg._obj
    declared = frozenset(sections) | frozenset(ignore)
    return ConfigView(cfg, stage, "", declared | {EXECUTION}, declared, reads)
