"""One home for each formulation of the local uncertainty and each bias model.

:data:`REGISTRY` (:data:`aerogs_cli.core.registry.FORMULATIONS`) maps ``bound.formulation``
to its :class:`Formulation`, :data:`BIAS_MODELS` maps ``bound.bias`` to its :class:`BiasModel`.  The configuration accepts exactly their
keys; bounds, coverage, the controller design and tuning dispatch through them.  A new
formulation is one module of this package that passes its :class:`Formulation` to
:func:`register` (every module here is imported, in name order), plus its test.
"""

from __future__ import annotations

from ...core.registry import BIAS_MODELS, discover
from ...core.registry import FORMULATIONS as REGISTRY
from .base import BiasModel, Formulation, MemberPieces, bias_model, formulation, register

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

# every module of the package registers its formulation when imported (name order)
discover(__name__, __path__, skip=("base",))

from .normalized import sqrtm_spd  # noqa: E402  (a helper other modules use)
