"""One home for each formulation of the local uncertainty and each bias model.

:data:`REGISTRY` maps ``bound.formulation`` to its :class:`Formulation`, :data:`BIAS_MODELS`
maps ``bound.bias`` to its :class:`BiasModel`.  The configuration accepts exactly their
keys; bounds, coverage, the controller design and tuning dispatch through them.  A new
formulation is one module of this package that passes its :class:`Formulation` to
:func:`register` (every module here is imported, in name order), plus its test.
"""

from __future__ import annotations

import importlib
import pkgutil

from ...core.errors import ConfigError
from .base import BiasModel, Formulation, MemberPieces

__all__ = [
    "Formulation",
    "MemberPieces",
    "BiasModel",
    "REGISTRY",
    "BIAS_MODELS",
    "register",
    "formulation",
    "bias_model",
    "sqrtm_spd",
]

#: Formulations by name, in storage order.
REGISTRY: dict[str, Formulation] = {}

#: Bias models by name.
BIAS_MODELS: dict[str, BiasModel] = {
    "gravity": BiasModel("gravity", True, "G computed exactly online; the nominal covers N - G"),
    "constant": BiasModel("constant", False, "the whole of N in the cluster's constant nominal (paper)"),
}


def register(f: Formulation) -> Formulation:
    """Add ``f`` to :data:`REGISTRY` under ``f.name`` (replacing one of that name); returns it."""
    REGISTRY[f.name] = f
    return f


def _lookup(table: dict, name: str, what: str):
    try:
        return table[str(name)]
    except KeyError:
        raise ConfigError(f"unknown {what} {name!r}; known: {', '.join(table)}") from None


def formulation(name: str) -> Formulation:
    """The registered formulation ``name``; :class:`~aerogs_cli.core.errors.ConfigError` if none."""
    return _lookup(REGISTRY, name, "formulation")


def bias_model(name: str) -> BiasModel:
    """The bias model ``name``; :class:`~aerogs_cli.core.errors.ConfigError` if none."""
    return _lookup(BIAS_MODELS, name, "bias model")


# every module of the package registers its formulation when imported (name order)
for _mod in pkgutil.iter_modules(__path__):
    if _mod.name != "base":
        importlib.import_module(f"{__name__}.{_mod.name}")

from .normalized import sqrtm_spd  # noqa: E402  (a helper other modules use)
