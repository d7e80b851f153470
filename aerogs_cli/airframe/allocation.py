"""Rotor allocation of the X-configuration quadrotor and input saturation.

``[T_sum, tau_x, tau_y, tau_z] = B_UAV [T1, T2, T3, T4]`` with

    B_UAV = [[1, 1, 1, 1],
             [h, h, -h, -h],
             [-h, h, h, -h],
             [-k_psi, k_psi, -k_psi, k_psi]],    h = sqrt(2) L / 2,

``L = arm_length``.  The rows of ``B_UAV`` are mutually orthogonal, so its inverse is
``B_UAV^T diag(1/4, 1/(4 h^2), 1/(4 h^2), 1/(4 k_psi^2))`` (exact, no linear solve).

Inputs ``u = [T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]`` (N, N m), shape (n, 6) or
(6,).  Limits: ``thrust_min <= T_i <= thrust_max`` and ``|tau_j| <= joint_torque_max``.
"""

from __future__ import annotations

import functools

import math

import numpy as np

from ..core.config import ModelConfig
from ..core.errors import InputError

__all__ = ["allocation_matrix", "allocation_matrix_inverse", "allocate", "rotor_thrusts", "saturated"]


def allocation_matrix(model: ModelConfig) -> np.ndarray:
    """Allocation matrix B_UAV.

    Parameters
    ----------
    model : ModelConfig
        Uses ``arm_length`` (m) and ``k_psi`` (m).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        Maps rotor thrusts [T1..T4] (N) to [T_sum (N), tau_x, tau_y, tau_z (N m)].
    """
    h = math.sqrt(2.0) * model.arm_length / 2.0
    k = model.k_psi
    return np.array([
        [1.0, 1.0, 1.0, 1.0],
        [h, h, -h, -h],
        [-h, h, h, -h],
        [-k, k, -k, k],
    ])


def allocation_matrix_inverse(model: ModelConfig) -> np.ndarray:
    """Exact inverse of :func:`allocation_matrix`.

    Parameters
    ----------
    model : ModelConfig
        Uses ``arm_length`` (m) and ``k_psi`` (m).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        Maps [T_sum (N), tau_x, tau_y, tau_z (N m)] to rotor thrusts [T1..T4] (N).
    """
    B = allocation_matrix(model)
    return B.T / np.sum(B * B, axis=1)[None, :]


def _inputs(u) -> np.ndarray:
    try:
        a = np.asarray(u, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError("u must be a numeric array") from exc
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 6:
        raise InputError(f"u must have shape (6,) or (n, 6), got {np.shape(u)}")
    if not np.all(np.isfinite(a)):
        raise InputError("u must be finite")
    return a


@functools.lru_cache(maxsize=32)
def _matrices(model: ModelConfig) -> tuple[np.ndarray, np.ndarray]:
    """(B_UAV, B_UAV^-1) of a model, computed once (configs are frozen and hashable)."""
    A, A_inv = allocation_matrix(model), allocation_matrix_inverse(model)
    A.setflags(write=False)
    A_inv.setflags(write=False)
    return A, A_inv


def allocate(model: ModelConfig, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotor thrusts, applied inputs and saturation flags in one pass.

    Returns ``(thrusts (n, 4), u_applied (n, 6), flags (n, 6))`` as documented in
    :func:`rotor_thrusts` and :func:`saturated`.
    """
    a = _inputs(u)
    A, A_inv = _matrices(model)
    raw = a[:, :4] @ A_inv.T
    flags = np.empty(a.shape, dtype=bool)
    flags[:, :4] = (raw < model.thrust_min) | (raw > model.thrust_max)
    flags[:, 4:] = np.abs(a[:, 4:]) > model.joint_torque_max
    thrusts = np.clip(raw, model.thrust_min, model.thrust_max)
    applied = np.empty_like(a)
    applied[:, :4] = thrusts @ A.T
    applied[:, 4:] = np.clip(a[:, 4:], -model.joint_torque_max, model.joint_torque_max)
    return thrusts, applied, flags


def rotor_thrusts(model: ModelConfig, u) -> tuple[np.ndarray, np.ndarray]:
    """Rotor thrusts for the requested inputs, saturated, and the inputs really applied.

    Parameters
    ----------
    model : ModelConfig
        Uses ``arm_length``, ``k_psi``, ``thrust_min``, ``thrust_max`` (N) and
        ``joint_torque_max`` (N m).
    u : array_like, shape (n, 6) or (6,)
        Requested ``[T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]``, N and N m.

    Returns
    -------
    thrusts : numpy.ndarray, shape (n, 4)
        ``B_UAV^-1 [T_sum, tau_B]`` clipped to ``[thrust_min, thrust_max]``, N.
    u_applied : numpy.ndarray, shape (n, 6)
        ``[B_UAV thrusts, clip(tau_j, -joint_torque_max, joint_torque_max)]``, N and
        N m; equals ``u`` when no limit is active.
    """
    thrusts, applied, _ = allocate(model, u)
    return thrusts, applied


def saturated(model: ModelConfig, u) -> np.ndarray:
    """Which limits the requested inputs violate.

    Parameters
    ----------
    model : ModelConfig
        Physical constants (limits as in :func:`rotor_thrusts`).
    u : array_like, shape (n, 6) or (6,)
        Requested inputs, N and N m.

    Returns
    -------
    numpy.ndarray of bool, shape (n, 6)
        Columns 0-3: rotor i's unclipped thrust is outside ``[thrust_min, thrust_max]``;
        columns 4-5: ``|tau_j| > joint_torque_max``.
    """
    return allocate(model, u)[2]
