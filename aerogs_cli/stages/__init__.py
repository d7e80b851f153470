"""Stage declarations: each module turns one library result into one artifact.

Importing this package imports every module in it, and each module registers its stage
in :data:`aerogs_cli.pipeline.REGISTRY` (``register(StageSpec(...))``): adding a stage
is adding one module here.  Its place in the pipeline comes from its declared inputs
(:func:`aerogs_cli.pipeline.stage_order`), its file name and schema from its
declaration (:mod:`aerogs_cli.artifacts.schema`), and its command from the registry
(:mod:`aerogs_cli.cli.stages`) unless it has a hand-written one.
"""

from __future__ import annotations

import importlib
import pkgutil

__all__: list[str] = []

for _module in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    if not _module.startswith("_"):
        importlib.import_module(f"{__name__}.{_module}")
        __all__.append(_module)
