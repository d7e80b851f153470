"""The Airframe interface: what every stage needs to know about a vehicle.

An airframe is a Model of constants (kinematic tree, inertias, rotors, limits) with
algorithms that never modify it.  Coordinates are shared by every airframe:

    q = [z, phi, theta, psi, j_1 .. j_m]     (m, rad),   n = 4 + m,

the base height, ZYX Euler angles ``R = Rz(psi) Ry(theta) Rx(phi)`` and the arm joint
angles; the horizontal position of the base is held.  The equations of motion are

    M(q, p) q_ddot + N(q, q_dot, p) = Q = B(q) u,
    u = [T_sum, tau_x, tau_y, tau_z, tau_1 .. tau_m]   (N, N m),

with ``p = [m_p, a, b, c]`` a solid cuboid payload (kg, m) held at the grasp frame.
``B(q) = blockdiag(cos(phi) cos(theta), W(phi, theta)^T, I_m)`` (collective thrust along
the body z axis projected on world z; body torques about the base origin mapped to
Euler-angle forces by the transpose of ``omega_body = W q_dot[1:4]``), the same for
every airframe with these coordinates, so it is implemented here once.

Conventions of every method
---------------------------
* ``q``, ``qd``: shape (k, n) or (n,); ``payload``: (k, 4) or (4,); batch sizes of 1
  broadcast; results keep the batch axis: (k, n, n) matrices, (k, n) vectors.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from .rotors import RotorTable

__all__ = ["Airframe", "Hover", "euler_rate_matrix", "batch", "payload_batch", "rk4"]


def batch(x, width: int, name: str) -> np.ndarray:
    """``x`` as a float array of shape (k, width) (a single row becomes k = 1)."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array") from exc
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width:
        raise InputError(f"{name} must have shape ({width},) or (k, {width}), got {np.shape(x)}")
    return a


def rk4(acc, x: np.ndarray, v: np.ndarray, h: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` classical Runge-Kutta steps of ``x' = v, v' = acc(x, v)`` with step ``h`` (s).

    ``acc(x, v)`` returns the acceleration, shape of ``v``; returns the final ``(x, v)``.
    """
    for _ in range(steps):
        k1v = acc(x, v)
        k2q = v + 0.5 * h * k1v
        k2v = acc(x + 0.5 * h * v, k2q)
        k3q = v + 0.5 * h * k2v
        k3v = acc(x + 0.5 * h * k2q, k3q)
        k4q = v + h * k3v
        k4v = acc(x + h * k3q, k4q)
        x = x + (h / 6.0) * (v + 2.0 * k2q + 2.0 * k3q + k4q)
        v = v + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return x, v


def payload_batch(payload) -> np.ndarray:
    """A validated payload batch, shape (k, 4): finite, non-negative ``[m_p, a, b, c]``."""
    p = batch(payload, 4, "payload")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise InputError("payload mass and dimensions must be finite and non-negative")
    return p


def euler_rate_matrix(phi, theta) -> np.ndarray:
    """W(phi, theta), shape (k, 3, 3): body angular velocity = W [phi_dot, theta_dot, psi_dot].

    ``W = [[1, 0, -s_theta], [0, c_phi, s_phi c_theta], [0, -s_phi, c_phi c_theta]]``
    for ZYX Euler angles.
    """
    phi, theta = np.atleast_1d(np.asarray(phi, float)), np.atleast_1d(np.asarray(theta, float))
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    W = np.zeros(phi.shape + (3, 3))
    W[:, 0, 0] = 1.0
    W[:, 0, 2] = -st
    W[:, 1, 1] = cp
    W[:, 1, 2] = sp * ct
    W[:, 2, 1] = -sp
    W[:, 2, 2] = cp * ct
    return W


@dataclass(frozen=True)
class Hover:
    """Hover at rest (level, joints at ``q``): what the rotors must give.

    Attributes
    ----------
    u : ndarray, shape (n,)
        ``B^-1 G``: collective thrust (N), body torques and joint torques (N m).
    thrusts : ndarray, shape (r,)
        Minimum-norm rotor thrusts of ``u[:4]``, unclipped, N.
    margin : ndarray, shape (r,)
        ``(thrust_max - T_i) / thrust_max``: the fraction of each rotor's range left.
    feasible : bool
        Every thrust within its limits.
    """

    u: np.ndarray
    thrusts: np.ndarray
    margin: np.ndarray
    feasible: bool


class Airframe(ABC):
    """A vehicle in the coordinates ``q = [z, phi, theta, psi, joints]``.

    Subclasses set the constants below and implement :meth:`mass_matrix`,
    :meth:`bias_forces`, :meth:`gravity` and :meth:`plant`.

    Attributes
    ----------
    kind : str
        ``"paper"`` or ``"urdf"``.
    n : int
        Degrees of freedom, 4 + number of arm joints.
    names, units : tuple of str, length n
        Coordinate names and units (``z`` in m, the rest in rad).
    joint_low, joint_high : ndarray, shape (n - 4,)
        Joint limits, rad.
    joint_torque_max : ndarray, shape (n - 4,)
        Symmetric joint torque limits, N m.
    rotors : RotorTable
    g : float
        Gravity, m/s^2.
    """

    kind: str = ""
    n: int
    names: tuple
    units: tuple
    joint_low: np.ndarray
    joint_high: np.ndarray
    joint_torque_max: np.ndarray
    rotors: RotorTable
    g: float

    # -- dynamics ------------------------------------------------------------------
    @abstractmethod
    def mass_matrix(self, q, payload) -> np.ndarray:
        """M(q, payload), shape (k, n, n): kg, kg m, kg m^2."""

    @abstractmethod
    def bias_forces(self, q, qd, payload) -> np.ndarray:
        """N(q, qd, payload) = C qd + G, shape (k, n): N and N m."""

    @abstractmethod
    def gravity(self, q, payload) -> np.ndarray:
        """G(q, payload), shape (k, n): N and N m."""

    def dynamics(self, q, qd, payload) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(M, N, G)`` at the same states in one call, shapes (k, n, n), (k, n), (k, n).

        The same values as :meth:`mass_matrix`, :meth:`bias_forces` and :meth:`gravity`
        (an airframe may compute them in one pass).
        """
        return self.mass_matrix(q, payload), self.bias_forces(q, qd, payload), self.gravity(q, payload)

    @abstractmethod
    def plant(self):
        """A new single-state plant (working buffers of its own) for the simulator.

        The plant has ``set_payload(p)``, ``mass_matrix(q)``, ``bias_forces(q, qd)``,
        ``gravity(q)``, ``forward_dynamics(q, qd, Q)`` and
        ``integrate(q, qd, u, disturbance, h, steps)`` (fixed-step RK4 with ``u`` held).
        """

    @abstractmethod
    def total_mass(self) -> float:
        """Mass of the vehicle without payload, kg."""

    @abstractmethod
    def centre_of_mass(self, q, payload=None) -> np.ndarray:
        """Centre of mass in the base frame at joints ``q[4:]``, shape (3,), m."""

    # -- inputs (shared) -----------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return self.n - 4

    def input_matrix(self, q) -> np.ndarray:
        """B(q), shape (k, n, n), dimensionless: ``Q = B u`` (module docstring)."""
        q = batch(q, self.n, "q")
        B = np.zeros((q.shape[0], self.n, self.n))
        B[:, 0, 0] = np.cos(q[:, 1]) * np.cos(q[:, 2])
        B[:, 1:4, 1:4] = np.swapaxes(euler_rate_matrix(q[:, 1], q[:, 2]), 1, 2)
        idx = np.arange(4, self.n)
        B[:, idx, idx] = 1.0
        return B

    def generalized_force(self, q, u) -> np.ndarray:
        """``Q = B(q) u`` without forming B; q, u of shape (..., n) -> (..., n)."""
        q = np.asarray(q, float)
        u = np.asarray(u, float)
        if q.ndim == 1 and u.ndim == 1:
            sp, cp, st, ct = math.sin(q[1]), math.cos(q[1]), math.sin(q[2]), math.cos(q[2])
            T, tx, ty, tz = u[0], u[1], u[2], u[3]
            head = np.array([cp * ct * T, tx, cp * ty - sp * tz, -st * tx + sp * ct * ty + cp * ct * tz])
            return np.concatenate([head, u[4:]])
        sp, cp = np.sin(q[..., 1]), np.cos(q[..., 1])
        st, ct = np.sin(q[..., 2]), np.cos(q[..., 2])
        T, tx, ty, tz = u[..., 0], u[..., 1], u[..., 2], u[..., 3]
        head = np.stack([cp * ct * T, tx, cp * ty - sp * tz, -st * tx + sp * ct * ty + cp * ct * tz], axis=-1)
        return np.concatenate([head, u[..., 4:]], axis=-1)

    def inputs_from_force(self, q, Q) -> np.ndarray:
        """``u = B(q)^-1 Q`` without forming B; singular where ``cos(phi) cos(theta) = 0``."""
        q = np.asarray(q, float)
        Q = np.asarray(Q, float)
        sp, cp, st, ct = np.sin(q[..., 1]), np.cos(q[..., 1]), np.sin(q[..., 2]), np.cos(q[..., 2])
        qz, qphi, qth, qpsi = Q[..., 0], Q[..., 1], Q[..., 2], Q[..., 3]
        a = (qpsi + st * qphi) / ct
        head = np.stack([qz / (cp * ct), qphi, cp * qth + sp * a, -sp * qth + cp * a], axis=-1)
        return np.concatenate([head, Q[..., 4:]], axis=-1)

    # -- allocation ------------------------------------------------------------------
    def allocate(self, u) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rotor thrusts, applied inputs and saturation flags.

        Parameters
        ----------
        u : array_like, shape (k, n) or (n,)
            Requested inputs, N and N m.

        Returns
        -------
        thrusts : ndarray, shape (k, r)
            Minimum-norm thrusts clipped to the rotor limits, N.
        applied : ndarray, shape (k, n)
            The rotors' wrench and the joint torques clipped to ``joint_torque_max``.
        flags : ndarray of bool, shape (k, r + n - 4)
            Rotor (first r columns) or joint (last n - 4) limit exceeded.
        """
        a = batch(u, self.n, "u")
        if not np.all(np.isfinite(a)):
            raise InputError("u must be finite")
        thrusts, wrench, rflags = self.rotors.allocate(a[:, :4])
        lim = self.joint_torque_max
        applied = np.concatenate([wrench, np.clip(a[:, 4:], -lim, lim)], axis=1)
        flags = np.concatenate([rflags, np.abs(a[:, 4:]) > lim], axis=1)
        return thrusts, applied, flags

    def thrusts_unsaturated(self, u) -> np.ndarray:
        """Minimum-norm rotor thrusts of u without clipping, (k, r), N."""
        return np.asarray(u, float)[..., :4] @ self.rotors.allocation_pinv().T

    def hover(self, joints=None, payload=None) -> Hover:
        """Hover at rest at level attitude (joints default to 0, payload to none)."""
        q = np.zeros(self.n)
        if joints is not None:
            q[4:] = joints
        G = self.gravity(q, np.zeros(4) if payload is None else payload)[0]
        u = self.inputs_from_force(q, G)
        T = self.rotors.allocation_pinv() @ u[:4]
        tmax, tmin = self.rotors.thrust_max, self.rotors.thrust_min
        feasible = bool(np.all((T >= tmin) & (T <= tmax)))
        return Hover(u=u, thrusts=T, margin=(tmax - T) / tmax, feasible=feasible)
