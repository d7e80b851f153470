"""The online controller: what a law returns (:class:`Command`), what a law is
(:class:`ControlLaw`), and the :class:`FlightController` a user steps (velocity filter,
law, actuation), one call per control period.  The laws themselves are in
:mod:`aerogs_cli.laws`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..airframe.actuation import Actuation

__all__ = ["Command", "ControlLaw", "Step", "FlightController"]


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


@runtime_checkable
class ControlLaw(Protocol):
    """What the simulator, the flight controller and the registry need of a control law.

    A law maps B measured states, references and declared payloads to B generalised
    forces in one call; a module of :mod:`aerogs_cli.laws` registers its builder.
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
        return Step(a.thrusts, a.u[:, 4:], a.u, cmd.Q, cmd.clusters, cmd.weights, a.saturated)

    def step(self, q, qd, q_des, qd_des, qdd_des, payload) -> Step:
        """One step of one vehicle: q, qd (measured), q_des, qd_des, qdd_des (6,), payload (4,)."""
        args = [np.asarray(a, float)[None] for a in (q, qd, q_des, qd_des, qdd_des, payload)]
        s = self.step_batch(*args)
        return Step(s.rotor_thrusts[0], s.joint_torques[0], s.u[0], s.Q[0], s.clusters[0], s.weights[0],
                    bool(s.saturated[0]))  # fmt: skip
