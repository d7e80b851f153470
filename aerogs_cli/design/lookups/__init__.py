"""One home for each scheduler lookup.

:data:`REGISTRY` (:data:`aerogs_cli.core.registry.LOOKUPS`) maps ``scheduler.lookup`` to
its :class:`LookupKind` (the key it measures distances in, and whether it searches the
cluster centroids or the training samples' vote).  The configuration accepts exactly
its keys; :class:`~aerogs_cli.design.scheduler.ScheduleLookup` and the C tables
dispatch through it.  A new lookup is one module of this package that passes its
:class:`LookupKind` to :func:`register` (every module here is imported, in name order),
plus its test.
"""

from __future__ import annotations

from ...core.registry import LOOKUPS as REGISTRY
from ...core.registry import discover
from .base import SEARCHES, LookupKind, lookup_kind, register

__all__ = ["LookupKind", "REGISTRY", "SEARCHES", "register", "lookup_kind", "discover_plugins"]


def discover_plugins() -> list[str]:
    """Import every module of this package not imported yet (each registers its
    lookup); returns the modules imported, in name order."""
    return discover(__name__, __path__, skip=("base",))


discover_plugins()
