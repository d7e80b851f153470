"""Airframes: the vehicle a design is for, behind one interface (:class:`Airframe`).

* :mod:`.base`: the interface, coordinates ``q = [z, phi, theta, psi, joints]``, B(q).
* :mod:`.paper`: the paper's vehicle (generated code, the fast path).
* :mod:`.urdf`: a URDF vehicle through Pinocchio; :mod:`.freeflyer` the exact map to
  Pinocchio's free-flyer; :mod:`.urdf_tree` the checks of a URDF file.
* :mod:`.rotors`: rotor tables and minimum-norm allocation for coplanar rotors.

:func:`airframe` builds the airframe of a config (cached per configuration).
"""

from __future__ import annotations

import functools

from ..config import AirframeConfig, Config, ModelConfig
from ..errors import InputError
from .base import Airframe, Hover
from .paper import PaperAirframe
from .rotors import RotorTable, plus_layout, x_layout

__all__ = ["Airframe", "Hover", "PaperAirframe", "RotorTable", "airframe", "as_airframe", "x_layout", "plus_layout"]


@functools.lru_cache(maxsize=16)
def _build(af: AirframeConfig, model: ModelConfig) -> Airframe:
    if af.kind == "paper":
        return PaperAirframe(model)
    from .urdf import UrdfAirframe

    return UrdfAirframe(af, g=model.g)


def airframe(cfg: Config) -> Airframe:
    """The airframe of a config: ``[airframe]`` (and ``[model]`` for the paper's and for g)."""
    return _build(cfg.airframe, cfg.model)


def as_airframe(x) -> Airframe:
    """An :class:`Airframe` from an airframe, a whole :class:`Config` or a :class:`ModelConfig`."""
    if isinstance(x, Airframe):
        return x
    if isinstance(x, Config):
        return airframe(x)
    if isinstance(x, ModelConfig):
        return _build(AirframeConfig(), x)
    raise InputError(f"expected an airframe, a Config or a ModelConfig, got {type(x).__name__}")
