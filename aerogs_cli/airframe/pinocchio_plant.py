"""The same UAV + arm + payload system, built independently as a Pinocchio model.

Used as the simulator's plant (fast single-state forward dynamics with the articulated
body algorithm) and as an independent check of the generated equations of motion.

Kinematic chain (world z up, gravity ``-g e_z``)::

    world -- prismatic z (z) -- revolute z (psi) -- revolute y (theta)
          -- revolute x (phi) [UAV body]
          -- revolute y at r0 (eps1) [link 1]
          -- revolute y at link 1's tip (eps2) [link 2 + payload]

Pinocchio's configuration order is therefore ``[z, psi, theta, phi, eps1, eps2]``; every
public method takes and returns the project's order ``[z, phi, theta, psi, eps1, eps2]``
(the permutation swaps entries 1 and 3, and is its own inverse).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..core.config import ModelConfig
from ..core.errors import InputError
from .base import rk4

__all__ = ["PinocchioPlant"]

# project index of each pinocchio coordinate (an involution: also the inverse map)
_PERM = np.array([0, 3, 2, 1, 4, 5])


def _vec(x, width: int, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array") from exc
    if a.shape != (width,):
        raise InputError(f"{name} must have shape ({width},), got {a.shape}")
    return a


def _rod(mass: float, length: float) -> pin.Inertia:
    """Thin rod hanging along -z from its joint: CoM at -length/2, no inertia about z."""
    i = mass * length**2 / 12.0
    return pin.Inertia(mass, np.array([0.0, 0.0, -length / 2.0]), np.diag([i, i, 0.0]))


class PinocchioPlant:
    """Pinocchio model of the aerial manipulator, single-state.

    Parameters
    ----------
    model : ModelConfig
        Physical constants.

    Attributes
    ----------
    pin_model : pinocchio.Model
        Constants (kinematic tree, inertias, gravity).  Link 2's inertia includes the
        current payload.
    pin_data : pinocchio.Data
        Work buffers of the algorithms; one per plant, so a plant is not thread-safe.
    payload : numpy.ndarray, shape (4,)
        Current payload ``[m_p, a, b, c]`` (kg, m, m, m); initially empty (zeros).

    Notes
    -----
    All methods take and return single states in the project's coordinate order
    ``[z, phi, theta, psi, eps1, eps2]``: ``q`` (m, rad), ``qd`` (m/s, rad/s), generalised
    forces ``Q`` (N for z, N m for the angles).
    """

    def __init__(self, model: ModelConfig):
        if not isinstance(model, ModelConfig):
            raise InputError("model must be an aerogs_cli.core.config.ModelConfig")
        self.config = model
        m = pin.Model()
        m.gravity = pin.Motion(np.array([0.0, 0.0, -model.g]), np.zeros(3))
        eye = pin.SE3.Identity()
        j_z = m.addJoint(0, pin.JointModelPZ(), eye, "z")
        j_psi = m.addJoint(j_z, pin.JointModelRZ(), eye, "psi")
        j_theta = m.addJoint(j_psi, pin.JointModelRY(), eye, "theta")
        j_phi = m.addJoint(j_theta, pin.JointModelRX(), eye, "phi")
        m.appendBodyToJoint(
            j_phi, pin.Inertia(model.m_uav, np.zeros(3), np.diag(model.inertia_uav)), eye
        )
        j_e1 = m.addJoint(j_phi, pin.JointModelRY(),
                          pin.SE3(np.eye(3), np.array(model.r0, dtype=float)), "eps1")
        m.appendBodyToJoint(j_e1, _rod(model.link1_mass, model.link1_length), eye)
        j_e2 = m.addJoint(j_e1, pin.JointModelRY(),
                          pin.SE3(np.eye(3), np.array([0.0, 0.0, -model.link1_length])),
                          "eps2")
        self._link2_joint = j_e2
        self._link2 = _rod(model.link2_mass, model.link2_length)
        m.inertias[j_e2] = self._link2.copy()
        self.pin_model = m
        self.pin_data = m.createData()
        self.payload = np.zeros(4)

    def set_payload(self, payload) -> None:
        """Attach a payload to the gripper (adds its inertia to link 2's body).

        Parameters
        ----------
        payload : array_like, shape (4,)
            ``[m_p, a, b, c]``: mass (kg) and cuboid dimensions along link 2's x, y, z
            (m), centre at the tip of link 2.  ``m_p = 0`` is an empty gripper.
        """
        p = _vec(payload, 4, "payload")
        if not np.all(np.isfinite(p)) or np.any(p < 0):
            raise InputError("payload must be finite and non-negative")
        mp, a, b, c = p
        inertia = (mp / 12.0) * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        body = pin.Inertia(mp, np.array([0.0, 0.0, -self.config.link2_length]), inertia)
        self.pin_model.inertias[self._link2_joint] = self._link2 + body
        self.payload = p.copy()

    @staticmethod
    def _to_pin(x: np.ndarray) -> np.ndarray:
        return x[_PERM]

    def mass_matrix(self, q) -> np.ndarray:
        """Mass matrix M(q) by CRBA, symmetrised.

        Parameters
        ----------
        q : array_like, shape (6,)
            Coordinates, m and rad.

        Returns
        -------
        numpy.ndarray, shape (6, 6)
            kg, kg m, kg m^2.
        """
        qp = self._to_pin(_vec(q, 6, "q"))
        Mu = np.triu(pin.crba(self.pin_model, self.pin_data, qp))
        Mp = Mu + np.triu(Mu, 1).T
        return Mp[np.ix_(_PERM, _PERM)]

    def bias_forces(self, q, qd) -> np.ndarray:
        """Bias forces N(q, qd) = C qd + G (pinocchio ``nonLinearEffects``).

        Parameters
        ----------
        q : array_like, shape (6,)
            Coordinates, m and rad.
        qd : array_like, shape (6,)
            Rates, m/s and rad/s.

        Returns
        -------
        numpy.ndarray, shape (6,)
            N and N m.
        """
        qp = self._to_pin(_vec(q, 6, "q"))
        vp = self._to_pin(_vec(qd, 6, "qd"))
        return pin.nonLinearEffects(self.pin_model, self.pin_data, qp, vp)[_PERM].copy()

    def gravity(self, q) -> np.ndarray:
        """Generalised gravity G(q) (pinocchio ``computeGeneralizedGravity``).

        Parameters
        ----------
        q : array_like, shape (6,)
            Coordinates, m and rad.

        Returns
        -------
        numpy.ndarray, shape (6,)
            N and N m.
        """
        qp = self._to_pin(_vec(q, 6, "q"))
        return pin.computeGeneralizedGravity(self.pin_model, self.pin_data, qp)[_PERM].copy()

    def forward_dynamics(self, q, qd, Q) -> np.ndarray:
        """Accelerations q_ddot with M q_ddot + N = Q, by the articulated body algorithm.

        Parameters
        ----------
        q : array_like, shape (6,)
            Coordinates, m and rad.
        qd : array_like, shape (6,)
            Rates, m/s and rad/s.
        Q : array_like, shape (6,)
            Generalised forces, N and N m.

        Returns
        -------
        numpy.ndarray, shape (6,)
            m/s^2 and rad/s^2.
        """
        qp = self._to_pin(_vec(q, 6, "q"))
        vp = self._to_pin(_vec(qd, 6, "qd"))
        tp = self._to_pin(_vec(Q, 6, "Q"))
        return pin.aba(self.pin_model, self.pin_data, qp, vp, tp)[_PERM].copy()

    def integrate(self, q, qd, u, disturbance, h: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Fixed-step RK4 over ``steps`` steps of ``h`` s with the inputs ``u`` held.

        The generalised force follows the attitude within the interval:
        ``Q(t) = B(q(t)) u + disturbance``.  This is the simulator's inner loop, done in
        pinocchio's coordinate order with one conversion per call.

        Parameters
        ----------
        q, qd : ndarray, shape (6,)
            State at the start, m, rad and m/s, rad/s.
        u : ndarray, shape (6,)
            ``[T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]``, N and N m.
        disturbance : ndarray, shape (6,)
            External generalised force, N and N m.
        h : float
            Step, s.
        steps : int

        Returns
        -------
        q, qd : ndarray, shape (6,)
            State at the end.
        """
        from .dynamics import generalized_force

        m, d = self.pin_model, self.pin_data
        x = np.asarray(q, float)[_PERM]
        v = np.asarray(qd, float)[_PERM]
        u = np.asarray(u, float)
        dist = np.asarray(disturbance, float)

        def acc(xp, vp):
            tau = (generalized_force(xp[_PERM], u) + dist)[_PERM]
            return pin.aba(m, d, xp, vp, tau).copy()

        x, v = rk4(acc, x, v, h, steps)
        return x[_PERM], v[_PERM]
