"""The stage contract's config side: which config paths exist, and how a stage names them.

A stage declares the config it reads as *paths*: a whole section (``"tune"``) or a
single value (``"bound.bias"``, ``"scenario.eps1"``), spelled with the attributes of
:class:`aerogs_cli.config.Config` (``validation`` for the TOML table ``[validate]``).
"""

from __future__ import annotations

import types
import typing

from pydantic import BaseModel

from .config import Config

__all__ = ["EXECUTION", "config_path_error", "covers"]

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
