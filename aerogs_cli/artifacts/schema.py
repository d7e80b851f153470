"""The artifact schema: one HDF5 file per stage, its name and its required datasets.

This is a public interface (scripts and CI read these files); names listed here keep
their meaning.  More datasets may be added.

Each stage declares its file name, required datasets and attributes in its own module
(``aerogs_cli/stages/*.py``, :class:`aerogs_cli.pipeline.StageSpec`); the tables here
are live, read-only views of those declarations in pipeline order, so that they have
one home and a new stage appears in them by being registered.  They read the registry
when used, not at import (the stage modules import this package).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

__all__ = ["SCHEMA_VERSION", "STAGES", "FILENAMES", "REQUIRED_DATASETS", "REQUIRED_ATTRS"]

#: Bumped whenever a stored name or meaning changes; readers refuse other versions.
SCHEMA_VERSION = 2


def _order() -> tuple[str, ...]:
    from ..pipeline import stage_order

    return stage_order()


class _Stages(Sequence):
    """The registered stages in pipeline order; compares equal to a tuple or list of them."""

    def __getitem__(self, index):
        return _order()[index]

    def __len__(self) -> int:
        return len(_order())

    def __iter__(self) -> Iterator[str]:
        return iter(_order())

    def __contains__(self, name: object) -> bool:
        return name in _order()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, (tuple, list, _Stages)) and tuple(self) == tuple(other)

    __hash__ = None  # type: ignore[assignment]  (it changes when a stage registers)

    def __add__(self, other):
        return tuple(self) + tuple(other)

    def __radd__(self, other):
        return tuple(other) + tuple(self)

    def __repr__(self) -> str:
        return repr(_order())


class _Table(Mapping):
    """``stage -> one attribute of its declaration``, in pipeline order."""

    def __init__(self, attribute: str):
        self._attribute = attribute

    def __getitem__(self, stage: str) -> Any:
        from ..pipeline import registry

        spec = registry().get(stage)
        if spec is None:
            raise KeyError(stage)
        return getattr(spec, self._attribute)

    def __iter__(self) -> Iterator[str]:
        return iter(_order())

    def __len__(self) -> int:
        return len(_order())

    def __repr__(self) -> str:
        return repr(dict(self))


#: Pipeline order: a topological order of the declared inputs (ties in declaration order).
STAGES: Sequence[str] = _Stages()

#: ``stage -> artifact file name`` (``"sample" -> "samples.h5"``).
FILENAMES: Mapping[str, str] = _Table("filename")

#: ``stage -> datasets its artifact must hold``.
REQUIRED_DATASETS: Mapping[str, tuple[str, ...]] = _Table("required_datasets")

#: ``stage -> root attributes its artifact must hold``.
REQUIRED_ATTRS: Mapping[str, tuple[str, ...]] = _Table("required_attrs")
