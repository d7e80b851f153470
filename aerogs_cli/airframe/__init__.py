"""Rigid-body model of the UAV + 2-link arm + payload.

* :mod:`.dynamics`: vectorised M, C, G, N, V, T, B(q) and forward dynamics (generated
  symbolically by ``tools/generate_dynamics.py``).
* :mod:`.allocation`: X-configuration rotor allocation and input saturation.
* :mod:`.pinocchio_plant`: an independent Pinocchio model (simulator plant).
"""

from .allocation import allocate, allocation_matrix, allocation_matrix_inverse, rotor_thrusts, saturated
from .dynamics import (
    bias_forces,
    coriolis_matrix,
    forward_dynamics,
    generalized_force,
    gravity,
    inputs_from_force,
    input_matrix,
    input_matrix_inverse,
    kinetic_energy,
    mass_matrix,
    potential_energy,
)

__all__ = [
    "mass_matrix",
    "coriolis_matrix",
    "gravity",
    "bias_forces",
    "potential_energy",
    "kinetic_energy",
    "input_matrix",
    "input_matrix_inverse",
    "forward_dynamics",
    "generalized_force",
    "inputs_from_force",
    "allocation_matrix",
    "allocate",
    "allocation_matrix_inverse",
    "rotor_thrusts",
    "saturated",
    "PinocchioPlant",
]


def __getattr__(name: str):
    # the Pinocchio plant is imported on first use: the compiled loop never needs it
    if name == "PinocchioPlant":
        from .pinocchio_plant import PinocchioPlant

        return PinocchioPlant
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
