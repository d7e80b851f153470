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

from ...core.registry import BIAS_MODELS, FORMULATIONS

__all__ = ["Formulation", "MemberPieces", "BiasModel"]


class MemberPieces:
    """Scale-independent parts of the members' uncertainty, shared by every formulation.

    Parameters
    ----------
    Minv : ndarray, shape (k, n, n)
        ``M^-1`` of each member.
    M_hat : ndarray, shape (k, n, n)
        The member's (unscaled) cluster nominal inertia.
    R : ndarray, shape (k, n, n)
        ``M_hat^(1/2)`` (symmetric square root) of the member's cluster.
    eig : ndarray, shape (k, n)
        Ascending eigenvalues of ``R M^-1 R``.
    """

    def __init__(self, Minv: np.ndarray, M_hat: np.ndarray, R: np.ndarray, eig: np.ndarray):
        self.Minv, self.M_hat, self.R, self.eig = Minv, M_hat, R, eig
        self._minv_mhat = None

    @property
    def Minv_M_hat(self) -> np.ndarray:
        """``M^-1 M_hat`` (unscaled), shape (k, n, n), computed on first use."""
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
        """``A`` with ``Delta_a = A (N_hat - N)`` at unit nominal scale, (k,n,n), (k,n,n) -> (k,n,n)."""
        raise NotImplementedError

    def additive_error(self, Minv_r: np.ndarray, R: np.ndarray) -> np.ndarray:
        """``A r`` from ``M^-1 r`` (k, n) at unit nominal scale, shape (k, n)."""
        raise NotImplementedError

    def additive_scale(self, scale: np.ndarray) -> np.ndarray:
        """Factor of ``||Delta_a||`` for nominal scale ``s`` (any shape, same shape)."""
        raise NotImplementedError

    def q_gains(self, M_hat: np.ndarray, Kp: np.ndarray, Kd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Diagonal gains in ``x`` (K, n) -> q-space gain matrices ``(Kp', Kd')`` (K, n, n).

        ``M_hat`` (K, n, n) is the scaled nominal inertia; ``Kp'`` in N/m, N m/rad per unit error.
        """
        raise NotImplementedError

    def blended_loop(self, M_b: np.ndarray, Kp_q: np.ndarray, Kd_q: np.ndarray, Minv: np.ndarray):
        """The loop of a blended law in ``x`` coordinates, against the true plant.

        Parameters
        ----------
        M_b : ndarray, shape (k, n, n)
            Blended nominal inertia.
        Kp_q, Kd_q : ndarray, shape (k, n, n)
            Blended q-space gains.
        Minv : ndarray, shape (k, n, n)
            True ``M^-1``.

        Returns
        -------
        Kp, Kd : ndarray, shape (k, n, n)
            Loop gains in ``x`` (1/s^2, 1/s).
        Dm : ndarray, shape (k, n, n)
            ``Delta_m``.
        A : ndarray, shape (k, n, n)
            Additive error map, ``Delta_a = A (N_b - N)``.
        """
        raise NotImplementedError

    def effort_weight(self, M_hat: np.ndarray) -> np.ndarray:
        """``W`` (K, n, n) with ``tau^T tau = v^T W v``, from the scaled nominal inertia (K, n, n)."""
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
        """The members' bias in this model, (k, n) N | N m: ``N - G`` or ``N``."""
        return N - G if self.gravity_online else N

    def nominal_bias(self, N_hat: np.ndarray, N_hat_velocity: np.ndarray) -> np.ndarray:
        """The clusters' nominal bias in this model, (K, n): ``N_hat_velocity`` or ``N_hat``."""
        return N_hat_velocity if self.gravity_online else N_hat


def register(f: Formulation) -> Formulation:
    """Add ``f`` to the formulations under ``f.name``; returns it.

    Raises
    ------
    ValueError
        Another formulation has that name.
    """
    return FORMULATIONS.register(f.name, f)


def formulation(name: str) -> Formulation:
    """The registered formulation ``name``; :class:`~aerogs_cli.core.errors.ConfigError` if none."""
    return FORMULATIONS.lookup(name)


def bias_model(name: str) -> BiasModel:
    """The bias model ``name``; :class:`~aerogs_cli.core.errors.ConfigError` if none."""
    return BIAS_MODELS.lookup(name)



def register_bias(b: BiasModel) -> BiasModel:
    """Add ``b`` to the bias models under ``b.name``; returns it.

    Raises
    ------
    ValueError
        Another bias model has that name.
    """
    return BIAS_MODELS.register(b.name, b)
