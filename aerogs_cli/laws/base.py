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

Both laws evaluate their online model terms (G for the scheduled law; M and N for
computed torque) with the same compiled rigid-body engine (Pinocchio, one model per
declared payload), so their measured compute times compare like with like.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ..core.config import ModelConfig
from ..airframe import allocate, inputs_from_force
from ..airframe.allocation import allocation_matrix_inverse
from ..design.constants import ControllerDesign
from ..design.scheduler import ScheduleLookup

if TYPE_CHECKING:
    from ..airframe.pinocchio_plant import PinocchioPlant

__all__ = [
    "Command",
    "ControlLaw",
    "ScheduledController",
    "ComputedTorque",
    "Actuation",
    "Actuated",
    "FlightController",
    "Step",
    "schedule_vector",
]


@dataclass(frozen=True)
class Command:
    """A controller's output: one step (shapes below) or a batch (a leading axis B).

    Attributes
    ----------
    Q : ndarray, shape (6,)
        Generalised force, N and N m.
    clusters : ndarray of int, shape (k,)
        Clusters used, nearest first (k = 0 for computed torque).
    weights : ndarray, shape (k,)
    """

    Q: np.ndarray
    clusters: np.ndarray
    weights: np.ndarray

    def row(self, i: int) -> "Command":
        return Command(self.Q[i], self.clusters[i], self.weights[i])


def schedule_vector(q: np.ndarray, qd: np.ndarray, payload: np.ndarray) -> np.ndarray:
    """``[eps1, eps2, q_dot (6), m_p, a, b, c]``: (6,), (6,), (4,) -> (12,), or batched (B, 12)."""
    return np.concatenate([q[..., 4:6], qd, payload], axis=-1)


class _OnlineModel:
    """Exact model terms for a declared payload: one Pinocchio model per distinct payload."""

    def __init__(self, model: ModelConfig):
        self.model = model
        self._engines: dict[tuple, "PinocchioPlant"] = {}

    def engine(self, payload: np.ndarray) -> "PinocchioPlant":
        key = tuple(float(x) for x in payload)
        eng = self._engines.get(key)
        if eng is None:
            from ..airframe.pinocchio_plant import PinocchioPlant

            eng = PinocchioPlant(self.model)
            eng.set_payload(payload)
            self._engines[key] = eng
        return eng

    def gravity(self, q: np.ndarray, payload: np.ndarray) -> np.ndarray:
        """G for each row: q (B, 6), payload (B, 4) -> (B, 6), N and N m."""
        return np.stack([self.engine(p).gravity(x) for x, p in zip(q, payload)])

    def mass_and_bias(self, q, qd, payload) -> tuple[np.ndarray, np.ndarray]:
        """M (B, 6, 6) and N (B, 6) for each row."""
        engs = [self.engine(p) for p in payload]
        M = np.stack([e.mass_matrix(x) for e, x in zip(engs, q)])
        N = np.stack([e.bias_forces(x, v) for e, x, v in zip(engs, q, qd)])
        return M, N


@runtime_checkable
class ControlLaw(Protocol):
    """What the simulator, the flight controller and the registry need of a control law.

    A law maps B measured states, references and declared payloads to B generalised
    forces in one call; register a builder of it in :mod:`aerogs_cli.laws.registry`.
    """

    def batch(self, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray,
              qdd_des: np.ndarray, payload: np.ndarray) -> Command:  # fmt: skip
        """One control step for B states.

        Parameters
        ----------
        q, qd : ndarray, shape (B, 6)
            Measured (filtered) ``[z, phi, theta, psi, eps1, eps2]`` in m, rad and their
            rates in m/s, rad/s.
        q_des, qd_des, qdd_des : ndarray, shape (B, 6)
            Reference position (m, rad), velocity (m/s, rad/s), acceleration (m/s^2, rad/s^2).
        payload : ndarray, shape (B, 4)
            Declared payload ``[m_p, a, b, c]`` in kg, m, m, m.

        Returns
        -------
        Command
            ``Q`` (B, 6) in N and N m; ``clusters``, ``weights`` (B, k) (k = 0 for a
            law without clusters).
        """
        ...


class _OneStep:
    """``law(q, qd, q_des, qd_des, qdd_des, payload)`` on one state, through ``batch``."""

    def __call__(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        """One step: q, qd, q_des, qd_des, qdd_des of shape (6,), payload (4,)."""
        args = (q, qd, q_des, qd_des, qdd_des, payload)
        return self.batch(*(np.asarray(a, float)[None] for a in args)).row(0)


class ScheduledController(_OneStep):
    """Gain-scheduled inverse-dynamics PD law over the k nearest clusters.

    Parameters
    ----------
    model : ModelConfig
    design : ControllerDesign
    lookup : ScheduleLookup
        Its ``k`` is the number of blended clusters (1: hard switching).

    Notes
    -----
    ``batch`` works row by row in exact arithmetic order (``einsum``, no BLAS), so a
    scenario's result does not depend on which other scenarios share the batch.
    """

    def __init__(self, model: ModelConfig, design: ControllerDesign, lookup: ScheduleLookup):
        self.model = model
        self.design = design
        self.lookup = lookup
        self.online = _OnlineModel(model)

    def batch(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        """Blended law for B states: arrays (B, 6) and payload (B, 4) -> Q (B, 6)."""
        d = self.design
        nb = self.lookup.query(schedule_vector(q, qd, payload))
        idx, w = nb.clusters, nb.weights  # (B, k)
        Mb = np.einsum("bk,bkij->bij", w, d.M_hat[idx])
        Kpb = np.einsum("bk,bkij->bij", w, d.Kp_q[idx])
        Kdb = np.einsum("bk,bkij->bij", w, d.Kd_q[idx])
        Nb = np.einsum("bk,bki->bi", w, d.N_hat[idx])
        Q = (
            np.einsum("bij,bj->bi", Mb, qdd_des)
            + np.einsum("bij,bj->bi", Kdb, qd_des - qd)
            + np.einsum("bij,bj->bi", Kpb, q_des - q)
            + Nb
        )
        if d.gravity_online:
            Q = Q + self.online.gravity(q, payload)
        return Command(Q=Q, clusters=idx, weights=w)


class ComputedTorque(_OneStep):
    """Exact computed-torque law with uniform gains ``Kp = wn^2``, ``Kd = 2 wn``."""

    def __init__(self, model: ModelConfig, wn: float):
        self.model = model
        self.kp = wn * wn
        self.kd = 2.0 * wn
        self.online = _OnlineModel(model)

    def batch(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        M, N = self.online.mass_and_bias(q, qd, payload)
        y = qdd_des + self.kd * (qd_des - qd) + self.kp * (q_des - q)
        B = len(q)
        return Command(Q=np.einsum("bij,bj->bi", M, y) + N, clusters=np.zeros((B, 0), dtype=np.int64), weights=np.zeros((B, 0)))


@dataclass(frozen=True)
class Actuated:
    """Inputs after allocation (and saturation); a leading axis B for a batch.

    Attributes
    ----------
    u : ndarray, shape (6,)
        ``[T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]`` as applied, N and N m.
    thrusts : ndarray, shape (4,)
        Rotor thrusts, N.
    saturated : bool or ndarray of bool, shape (B,)
        Any rotor or joint at its limit.
    """

    u: np.ndarray
    thrusts: np.ndarray
    saturated: np.ndarray


class Actuation:
    """``Q -> u = B(q)^-1 Q -> rotor thrusts -> saturation -> u applied``."""

    def __init__(self, model: ModelConfig, saturation: bool = True):
        self.model = model
        self.saturation = saturation
        self.A_inv = allocation_matrix_inverse(model)

    def batch(self, q: np.ndarray, Q: np.ndarray) -> Actuated:
        """q, Q of shape (B, 6) -> u (B, 6), thrusts (B, 4), saturated (B,)."""
        u = inputs_from_force(q, Q)
        if not self.saturation:
            return Actuated(u=u, thrusts=np.einsum("ij,bj->bi", self.A_inv, u[:, :4]), saturated=np.zeros(len(q), bool))
        thrusts, applied, flags = allocate(self.model, u)
        return Actuated(u=applied, thrusts=thrusts, saturated=flags.any(axis=1))

    def __call__(self, q: np.ndarray, Q: np.ndarray) -> Actuated:
        a = self.batch(np.asarray(q, float)[None], np.asarray(Q, float)[None])
        return Actuated(u=a.u[0], thrusts=a.thrusts[0], saturated=bool(a.saturated[0]))


@dataclass(frozen=True)
class Step:
    """One control step of :class:`FlightController` (a leading axis B for a batch).

    Attributes
    ----------
    rotor_thrusts : ndarray, shape (4,)
        T1..T4, N.
    joint_torques : ndarray, shape (2,)
        tau_j1, tau_j2, N m.
    u : ndarray, shape (6,)
        ``[T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]`` as applied, N and N m.
    Q : ndarray, shape (6,)
        Generalised force the law asked for, N and N m.
    clusters, weights : ndarray, shape (k,)
        Clusters blended, nearest first, and their weights.
    saturated : bool or ndarray of bool, shape (B,)
    """

    rotor_thrusts: np.ndarray
    joint_torques: np.ndarray
    u: np.ndarray
    Q: np.ndarray
    clusters: np.ndarray
    weights: np.ndarray
    saturated: np.ndarray


class FlightController:
    """The online controller a user steps: measured state in, rotor thrusts and joint torques out.

    Filters the measured velocity with the tuned derivative filter ``1/(T s + 1)``
    (exactly discretised at the control period), applies a control law (scheduled,
    hard-switch, global or computed torque) and the actuation (``B(q)^-1``, allocation,
    saturation).

    Parameters
    ----------
    law : controller
        An object with ``batch(q, qd, q_des, qd_des, qdd_des, payload) -> Command``.
    actuation : Actuation
    T : float
        Derivative filter time constant, s.
    dt : float
        Control period, s.
    """

    def __init__(self, law, actuation: Actuation, T: float, dt: float):
        self.law = law
        self.actuation = actuation
        self.alpha = 1.0 - np.exp(-dt / T)
        self.reset()

    def reset(self) -> None:
        """Forget the filter state (the next step starts it from its measurement)."""
        self.qd_filtered_ = None

    def step_batch(self, q, qd, q_des, qd_des, qdd_des, payload, rows=None) -> Step:
        """One step for B scenarios: arrays (B, 6), payload (B, 4).

        ``rows`` (indices into a larger filter state) lets a batch keep stepping when
        some of its scenarios have stopped; by default all B rows are stepped.
        """
        sel = slice(None) if rows is None else rows
        if self.qd_filtered_ is None:
            self.qd_filtered_ = np.array(qd, float)
        else:
            self.qd_filtered_[sel] += self.alpha * (qd[sel] - self.qd_filtered_[sel])
        qf = self.qd_filtered_[sel]
        qm = q[sel]
        cmd = self.law.batch(qm, qf, q_des[sel], qd_des[sel], qdd_des[sel], payload[sel])
        a = self.actuation.batch(qm, cmd.Q)
        return Step(a.thrusts, a.u[:, 4:6], a.u, cmd.Q, cmd.clusters, cmd.weights, a.saturated)

    def step(self, q, qd, q_des, qd_des, qdd_des, payload) -> Step:
        """One step of one vehicle: q, qd (measured), q_des, qd_des, qdd_des (6,), payload (4,)."""
        args = [np.asarray(a, float)[None] for a in (q, qd, q_des, qd_des, qdd_des, payload)]
        s = self.step_batch(*args)
        return Step(s.rotor_thrusts[0], s.joint_torques[0], s.u[0], s.Q[0], s.clusters[0], s.weights[0],
                    bool(s.saturated[0]))  # fmt: skip
