"""The paper's airframe: X quadrotor with two uniform rods, constants from ``[model]``.

Its dynamics are the symbolically generated code of :mod:`aerogs_cli.model.dynamics`
(the fast path, numerically unchanged), its plant the hand-built Pinocchio chain of
:mod:`aerogs_cli.model.pinocchio_plant`, its allocation the exact X-layout inverse of
:mod:`aerogs_cli.model.allocation`.  The rotor table describes the same layout
(rotor i at ``(+-h, +-h, 0)``, ``h = sqrt(2) L / 2``) for reports and for the
generic allocation, which agrees with the exact inverse to rounding (a test checks it).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.config import ModelConfig
from ..core.errors import InputError
from . import allocation as _alloc
from . import dynamics as _dyn
from .base import Airframe
from .rotors import RotorTable

__all__ = ["PaperAirframe", "paper_rotors"]


def paper_rotors(model: ModelConfig) -> RotorTable:
    """The X layout of ``[model]`` as a rotor table (columns of ``B_UAV``)."""
    h = math.sqrt(2.0) * model.arm_length / 2.0
    # B_UAV columns: rotor 1 (h, h) ccw, 2 (-h, h) cw, 3 (-h, -h) ccw, 4 (h, -h) cw
    pos = np.array([[h, h, 0.0], [-h, h, 0.0], [-h, -h, 0.0], [h, -h, 0.0]])
    return RotorTable(
        names=("rotor1", "rotor2", "rotor3", "rotor4"), position=pos, axis=np.tile([0.0, 0.0, 1.0], (4, 1)),
        spin=np.array([1.0, -1.0, 1.0, -1.0]), k=np.full(4, model.k_psi),
        thrust_min=np.full(4, model.thrust_min), thrust_max=np.full(4, model.thrust_max),
    )  # fmt: skip


class PaperAirframe(Airframe):
    """The paper vehicle (n = 6).

    Parameters
    ----------
    model : ModelConfig
        Physical constants (``[model]``).
    """

    kind = "paper"

    def __init__(self, model: ModelConfig):
        if not isinstance(model, ModelConfig):
            raise InputError("model must be an aerogs_cli.config.ModelConfig")
        self.model = model
        self.n = 6
        self.names = ("z", "phi", "theta", "psi", "eps1", "eps2")
        self.units = ("m", "rad", "rad", "rad", "rad", "rad")
        self.joint_low = np.full(2, -np.inf)
        self.joint_high = np.full(2, np.inf)
        self.joint_torque_max = np.full(2, float(model.joint_torque_max))
        self.rotors = paper_rotors(model)
        self.g = float(model.g)

    def __eq__(self, other) -> bool:
        return isinstance(other, PaperAirframe) and other.model == self.model

    def __hash__(self) -> int:
        return hash(("paper", self.model))

    def mass_matrix(self, q, payload) -> np.ndarray:
        return _dyn.mass_matrix(self.model, q, payload)

    def bias_forces(self, q, qd, payload) -> np.ndarray:
        return _dyn.bias_forces(self.model, q, qd, payload)

    def gravity(self, q, payload) -> np.ndarray:
        return _dyn.gravity(self.model, q, payload)

    def input_matrix(self, q) -> np.ndarray:
        return _dyn.input_matrix(q)

    def generalized_force(self, q, u) -> np.ndarray:
        return _dyn.generalized_force(q, u)

    def inputs_from_force(self, q, Q) -> np.ndarray:
        return _dyn.inputs_from_force(q, Q)

    def allocate(self, u):
        return _alloc.allocate(self.model, u)

    def thrusts_unsaturated(self, u) -> np.ndarray:
        u = np.asarray(u, float)
        A_inv = _alloc.allocation_matrix_inverse(self.model)
        if u.ndim == 2:  # the same arithmetic as the simulator has always used
            return np.einsum("ij,bj->bi", A_inv, u[:, :4])
        return u[..., :4] @ A_inv.T

    def plant(self):
        from .pinocchio_plant import PinocchioPlant

        return PinocchioPlant(self.model)

    def total_mass(self) -> float:
        m = self.model
        return float(m.m_uav + m.link1_mass + m.link2_mass)

    def centre_of_mass(self, q, payload=None) -> np.ndarray:
        import pinocchio as pin

        pl = self.plant()
        if payload is not None:
            pl.set_payload(payload)
        x = np.asarray(q, float).copy()
        x[:4] = 0.0
        return np.asarray(pin.centerOfMass(pl.pin_model, pl.pin_data, x[[0, 3, 2, 1, 4, 5]])).copy()
