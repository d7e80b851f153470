"""The artifact schema: one HDF5 file per stage, its name and its required datasets.

This is a public interface (scripts and CI read these files); names listed here keep
their meaning.  More datasets may be added.

Each stage declares its file name, required datasets and attributes in its own module
(``aerogs_cli/stages/*.py``, :class:`aerogs_cli.pipeline.StageSpec`); the tables here
are live, read-only views of those declarations in pipeline order, so that they have
one home and a new stage appears in them by being registered.  The pipeline hands this
module its declarations (:func:`attach`) when it is imported; this floor never imports
the pipeline.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any, Callable

__all__ = ["SCHEMA_VERSION", "STAGES", "FILENAMES", "REQUIRED_DATASETS", "REQUIRED_ATTRS", "attach"]

#: Bumped whenever a stored name or meaning changes; readers refuse other versions.
SCHEMA_VERSION = 2


#: Where the declarations come from: ``order() -> stage names`` and ``declaration(name)``
#: (an object with ``filename``, ``required_datasets``, ``required_attrs``, or None).
_SOURCE: dict[str, Callable] = {"order": lambda: (), "declaration": lambda name: None}


def attach(order: Callable[[], tuple[str, ...]], declaration: Callable[[str], Any]) -> None:
    """Read the stages from ``order()`` and ``declaration(name)`` from now on (the pipeline
    calls this once, at its import)."""
    _SOURCE.update(order=order, declaration=declaration)


def _order() -> tuple[str, ...]:
    return tuple(_SOURCE["order"]())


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
        spec = _SOURCE["declaration"](stage)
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
