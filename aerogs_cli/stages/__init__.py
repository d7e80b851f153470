"""Stage declarations: each module turns one library result into one artifact.

Importing this package imports every module in it, and each module registers its stage
in :data:`aerogs_cli.pipeline.REGISTRY` (``register(StageSpec(...))``): adding a stage
is adding one module here (:func:`discover_stages`), plus its test.  Its place in the
pipeline comes from its declared inputs (:func:`aerogs_cli.pipeline.stage_order`), its
file name and schema from its declaration (:mod:`aerogs_cli.artifacts.schema`), and its
command (the generic one, :mod:`aerogs_cli.cli.stages`) from the registry.
"""

from __future__ import annotations

from ..core.registry import discover

__all__ = ["discover_stages"]


def discover_stages() -> list[str]:
    """Import every module of this package not imported yet (each registers its stage);
    returns the modules imported, in name order."""
    return discover(__name__, __path__)


discover_stages()
