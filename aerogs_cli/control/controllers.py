"""Controllers: the scheduled law and the comparisons, plus actuation.

Every controller maps the measured state, the reference and the declared payload to a
generalised force ``Q`` (6,).  :class:`Actuation` turns ``Q`` into physical inputs
``u = B(q)^-1 Q``, rotor thrusts and, optionally, saturated inputs.

``ScheduledController`` (paper eqs. 16, 19-21)
    ``Q = sum_i w_i [M_hat_i qdd_des + Kd'_i e_dot + Kp'_i e + N_hat_i] (+ G(q, payload))``
    over the ``k`` clusters of the lookup.  With ``k = 1`` it is the hard-switching law;
    with a one-cluster design, the global model.
``ComputedTorque``
    ``Q = M(q) (qdd_des + Kd e_dot + Kp e) + N(q, q_dot)`` with the exact model and the
    declared payload, uniform critically damped gains: the costly online computation
    that scheduling avoids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ModelConfig
from ..model import bias_forces, gravity, input_matrix_inverse, mass_matrix, rotor_thrusts, saturated
from ..model.allocation import allocation_matrix_inverse
from .design import ControllerDesign
from .scheduler import ScheduleLookup

__all__ = ["Command", "ScheduledController", "ComputedTorque", "Actuation", "Actuated", "schedule_vector"]


@dataclass(frozen=True)
class Command:
    """A controller's output at one step.

    Attributes
    ----------
    Q : ndarray, shape (6,)
        Generalised force, N and N m.
    clusters : ndarray of int, shape (k,)
        Clusters used, nearest first (empty for computed torque).
    weights : ndarray, shape (k,)
    """

    Q: np.ndarray
    clusters: np.ndarray
    weights: np.ndarray


def schedule_vector(q: np.ndarray, qd: np.ndarray, payload: np.ndarray) -> np.ndarray:
    """``[eps1, eps2, q_dot (6), m_p, a, b, c]`` of one state, shape (12,)."""
    return np.concatenate([q[4:6], qd, payload])


class ScheduledController:
    """Gain-scheduled inverse-dynamics PD law over the k nearest clusters.

    Parameters
    ----------
    model : ModelConfig
    design : ControllerDesign
    lookup : ScheduleLookup
        Its ``k`` is the number of blended clusters (1: hard switching).
    """

    def __init__(self, model: ModelConfig, design: ControllerDesign, lookup: ScheduleLookup):
        self.model = model
        self.design = design
        self.lookup = lookup

    def __call__(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        d = self.design
        nb = self.lookup.query(schedule_vector(q, qd, payload)[None])
        idx, w = nb.clusters[0], nb.weights[0]
        e = q_des - q
        ed = qd_des - qd
        Mb = np.tensordot(w, d.M_hat[idx], axes=1)
        Kpb = np.tensordot(w, d.Kp_q[idx], axes=1)
        Kdb = np.tensordot(w, d.Kd_q[idx], axes=1)
        Q = Mb @ qdd_des + Kdb @ ed + Kpb @ e + w @ d.N_hat[idx]
        if d.gravity_online:
            Q = Q + gravity(self.model, q, payload)[0]
        return Command(Q=Q, clusters=idx, weights=w)


class ComputedTorque:
    """Exact computed-torque law with uniform gains ``Kp = wn^2``, ``Kd = 2 wn``."""

    def __init__(self, model: ModelConfig, wn: float):
        self.model = model
        self.kp = wn * wn
        self.kd = 2.0 * wn

    def __call__(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        M = mass_matrix(self.model, q, payload)[0]
        N = bias_forces(self.model, q, qd, payload)[0]
        y = qdd_des + self.kd * (qd_des - qd) + self.kp * (q_des - q)
        return Command(Q=M @ y + N, clusters=np.zeros(0, dtype=np.int64), weights=np.zeros(0))


@dataclass(frozen=True)
class Actuated:
    """Inputs after allocation (and saturation).

    Attributes
    ----------
    u : ndarray, shape (6,)
        ``[T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]`` as applied, N and N m.
    thrusts : ndarray, shape (4,)
        Rotor thrusts, N.
    saturated : bool
        Any rotor or joint at its limit.
    """

    u: np.ndarray
    thrusts: np.ndarray
    saturated: bool


class Actuation:
    """``Q -> u = B(q)^-1 Q -> rotor thrusts -> saturation -> u applied``."""

    def __init__(self, model: ModelConfig, saturation: bool = True):
        self.model = model
        self.saturation = saturation
        self.A_inv = allocation_matrix_inverse(model)

    def __call__(self, q: np.ndarray, Q: np.ndarray) -> Actuated:
        u = input_matrix_inverse(q)[0] @ Q
        if not self.saturation:
            return Actuated(u=u, thrusts=self.A_inv @ u[:4], saturated=False)
        sat = bool(saturated(self.model, u).any())
        thrusts, applied = rotor_thrusts(self.model, u)
        return Actuated(u=applied[0], thrusts=thrusts[0], saturated=sat)
