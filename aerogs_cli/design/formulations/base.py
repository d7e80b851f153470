"""What a formulation of the local uncertainty is: the interface every one implements.

With a cluster's nominal model ``(M_hat, N_hat)`` in the inverse-dynamics law, a member
state's plant is ``x_ddot = (I + Delta_m) v + Delta_a`` in the formulation's coordinates
``x``.  A formulation says what ``x`` is, and with it: the 2-norm of ``Delta_m``, the
additive error map ``A`` (``Delta_a = A (N_hat - N)``), how diagonal gains in ``x`` become
q-space gain matrices, the effort weight ``W`` (``tau^T tau = v^T W v``), the units of
``gamma_a`` and the descriptions of the stored datasets.

A new formulation is one module that subclasses :class:`Formulation` and calls
:func:`aerogs_cli.design.formulations.register`; bounds, coverage, the controller design, the
tuning problem, the artifacts and the configuration pick it up from the registry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Formulation", "MemberPieces", "BiasModel"]


class MemberPieces:
    """Scale-independent parts of the members' uncertainty, shared by every formulation.

    Parameters
    ----------
    Minv : ndarray, shape (n, 6, 6)
        ``M^-1`` of each member.
    M_hat : ndarray, shape (n, 6, 6)
        The member's (unscaled) cluster nominal inertia.
    R : ndarray, shape (n, 6, 6)
        ``M_hat^(1/2)`` (symmetric square root) of the member's cluster.
    eig : ndarray, shape (n, 6)
        Ascending eigenvalues of ``R M^-1 R``.
    """

    def __init__(self, Minv: np.ndarray, M_hat: np.ndarray, R: np.ndarray, eig: np.ndarray):
        self.Minv, self.M_hat, self.R, self.eig = Minv, M_hat, R, eig
        self._minv_mhat = None

    @property
    def Minv_M_hat(self) -> np.ndarray:
        """``M^-1 M_hat`` (unscaled), shape (n, 6, 6), computed on first use."""
        if self._minv_mhat is None:
            self._minv_mhat = self.Minv @ self.M_hat
        return self._minv_mhat


@dataclass(frozen=True)
class Formulation:
    """One formulation of the local uncertainty (subclass and override every method).

    Attributes
    ----------
    name : str
        Registry key, the value of ``bound.formulation``; datasets ``gamma_m_<name>`` and
        ``gamma_a_<name>``.
    coordinates : str
        What ``x`` is, for docs and dataset descriptions.
    a_units : str
        Units of ``gamma_a`` (and of ``||Delta_a||``).
    dm_text, da_text : str
        The norms' formulas, for dataset descriptions.
    """

    name: str
    coordinates: str
    a_units: str
    dm_text: str
    da_text: str

    def delta_m_norm(self, pieces: MemberPieces, scale: np.ndarray) -> np.ndarray:
        """``||Delta_m||_2`` per member, shape (n,), with the member's nominal scale ``scale`` (n,)."""
        raise NotImplementedError

    def additive_map(self, Minv: np.ndarray, R: np.ndarray) -> np.ndarray:
        """``A`` with ``Delta_a = A (N_hat - N)`` at unit nominal scale, (n,6,6), (n,6,6) -> (n,6,6)."""
        raise NotImplementedError

    def additive_error(self, Minv_r: np.ndarray, R: np.ndarray) -> np.ndarray:
        """``A r`` from ``M^-1 r`` (n, 6) at unit nominal scale, shape (n, 6)."""
        raise NotImplementedError

    def additive_scale(self, scale: np.ndarray) -> np.ndarray:
        """Factor of ``||Delta_a||`` for nominal scale ``s`` (any shape, same shape)."""
        raise NotImplementedError

    def q_gains(self, M_hat: np.ndarray, Kp: np.ndarray, Kd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal gains in ``x`` (K, 6) -> q-space gain matrices ``(Kp', Kd')`` (K, 6, 6).

        ``M_hat`` (K, 6, 6) is the scaled nominal inertia; ``Kp'`` in N/m, N m/rad per unit error.
        """
        raise NotImplementedError

    def blended_loop(self, M_b: np.ndarray, Kp_q: np.ndarray, Kd_q: np.ndarray, Minv: np.ndarray):
        """The loop of a blended law in ``x`` coordinates, against the true plant.

        Parameters
        ----------
        M_b : ndarray, shape (n, 6, 6)
            Blended nominal inertia.
        Kp_q, Kd_q : ndarray, shape (n, 6, 6)
            Blended q-space gains.
        Minv : ndarray, shape (n, 6, 6)
            True ``M^-1``.

        Returns
        -------
        Kp, Kd : ndarray, shape (n, 6, 6)
            Loop gains in ``x`` (1/s^2, 1/s).
        Dm : ndarray, shape (n, 6, 6)
            ``Delta_m``.
        A : ndarray, shape (n, 6, 6)
            Additive error map, ``Delta_a = A (N_b - N)``.
        """
        raise NotImplementedError

    def effort_weight(self, M_hat: np.ndarray) -> np.ndarray:
        """``W`` (K, 6, 6) with ``tau^T tau = v^T W v``, from the scaled nominal inertia (K, 6, 6)."""
        raise NotImplementedError

    def gain_datasets(self, M_hat: np.ndarray, e_tol: float) -> dict[str, tuple[np.ndarray, str, str]]:
        """Extra datasets of ``gains.h5``: name -> (values, units, description); none by default."""
        return {}


@dataclass(frozen=True)
class BiasModel:
    """Which part of the bias forces the cluster's constant nominal covers.

    Attributes
    ----------
    name : str
        Registry key, the value of ``bound.bias``.
    gravity_online : bool
        The law adds the exact ``G(q, declared payload)``; the nominal covers ``N - G``.
    description : str
    """

    name: str
    gravity_online: bool
    description: str

    def member_bias(self, N: np.ndarray, G: np.ndarray) -> np.ndarray:
        """The members' bias in this model, (n, 6) N | N m: ``N - G`` or ``N``."""
        return N - G if self.gravity_online else N

    def nominal_bias(self, N_hat: np.ndarray, N_hat_velocity: np.ndarray) -> np.ndarray:
        """The clusters' nominal bias in this model, (K, 6): ``N_hat_velocity`` or ``N_hat``."""
        return N_hat_velocity if self.gravity_online else N_hat
