"""One home for each formulation of the local uncertainty and each bias model.

:data:`FORMULATIONS` (:data:`aerogs_cli.core.registry.FORMULATIONS`) maps ``bound.formulation``
to its :class:`Formulation`, :data:`BIAS_MODELS` maps ``bound.bias`` to its :class:`BiasModel`.  The configuration accepts exactly their
keys; bounds, coverage, the controller design and tuning dispatch through them.  A new
formulation is one module of this package that passes its :class:`Formulation` to
:func:`register`, a new bias model one that passes its :class:`BiasModel` to
:func:`register_bias` (every module here is imported, in name order), plus its test.
"""

from __future__ import annotations

from ...core.registry import BIAS_MODELS, FORMULATIONS, discover
from .base import BiasModel, Formulation, MemberPieces, bias_model, formulation, register, register_bias

__all__ = [
    "Formulation",
    "MemberPieces",
    "BiasModel",
    "FORMULATIONS",
    "BIAS_MODELS",
    "register",
    "register_bias",
    "discover_plugins",
    "formulation",
    "bias_model",
    "sqrtm_spd",
]


def discover_plugins() -> list[str]:
    """Import every module of this package not imported yet (each registers its
    formulation or bias model); returns the modules imported, in name order."""
    return discover(__name__, __path__, skip=("base",))


discover_plugins()

from .normalized import sqrtm_spd  # noqa: E402  (a helper other modules use)
