"""Airframes: the vehicle a design is for, behind one interface (:class:`Airframe`).

* :mod:`.base`: the interface, coordinates ``q = [z, phi, theta, psi, joints]``, B(q).
* :mod:`.paper`: the paper's vehicle (generated code, the fast path).
* :mod:`.urdf`: a URDF vehicle through Pinocchio; :mod:`.freeflyer` the exact map to
  Pinocchio's free-flyer; :mod:`.urdf_tree` the checks of a URDF file.
* :mod:`.rotors`: rotor tables and minimum-norm allocation for coplanar rotors.

:func:`airframe` builds the airframe of a config (cached per configuration).
"""

from __future__ import annotations

from ..config import AirframeConfig, Config, ModelConfig, config_to_json
from ..errors import InputError
from .base import Airframe, Hover
from .paper import PaperAirframe
from .rotors import RotorTable, plus_layout, x_layout

__all__ = ["Airframe", "Hover", "PaperAirframe", "RotorTable", "airframe", "as_airframe", "x_layout", "plus_layout"]


_CACHE: dict[str, Airframe] = {}


def _build(af: AirframeConfig, model: ModelConfig) -> Airframe:
    """One airframe per configuration (keyed by the sections' JSON; a URDF is read once)."""
    if af.kind == "paper":
        return PaperAirframe(model)
    key = config_to_json(af) + config_to_json(model)
    if key not in _CACHE:
        from .urdf import UrdfAirframe

        if len(_CACHE) >= 16:
            _CACHE.clear()
        _CACHE[key] = UrdfAirframe(af, g=model.g)
    return _CACHE[key]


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
