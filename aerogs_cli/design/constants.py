"""The controller's constants: per-cluster nominal models and q-space gain matrices.

From the diagonal gains tuned in the formulation's coordinates ``x`` (``gains.h5``), the
formulation (:mod:`aerogs_cli.design.formulations`) gives the q-space gain matrices, e.g.
``Kp' = R Kp R`` (``normalized``, ``R = M_hat^(1/2)``) or ``Kp' = M_hat Kp`` (``paper``, eq. 16),
so that, with a perfect nominal model, every cluster's law gives
``x_ddot = x_ddot_des + Kd e_x_dot + Kp e_x``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robust.blend import cap_weights
from .formulations import formulation as _formulation

__all__ = ["ControllerDesign"]


@dataclass(frozen=True)
class ControllerDesign:
    """Per-cluster constants of the scheduled law (K clusters).

    Attributes
    ----------
    M_hat : ndarray, shape (K, 6, 6)
        Nominal inertia (member mean times nominal scale).
    N_hat : ndarray, shape (K, 6)
        Nominal bias: velocity part ``N_hat_velocity`` when gravity is online, else ``N_hat``.
    Kp_q, Kd_q : ndarray, shape (K, 6, 6)
        Gain matrices in q space (N/m, N m/rad ... per unit error).
    gravity_online : bool
        Add the exact ``G(q, declared payload)`` to the law.
    formulation : str
    blend_cap : ndarray, shape (K,), optional
        Largest weight the other blended clusters may carry when a cluster is the nearest
        (``gains.h5`` ``blend_cap``, proven by :mod:`aerogs_cli.robust.blend`); None: no cap.
    """

    M_hat: np.ndarray
    N_hat: np.ndarray
    Kp_q: np.ndarray
    Kd_q: np.ndarray
    gravity_online: bool
    formulation: str
    blend_cap: np.ndarray | None = None

    @property
    def n_clusters(self) -> int:
        return len(self.M_hat)

    def blend_weights(self, clusters: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """The weights the law blends with: the lookup's (n, k), nearest first, with the
        others' mass capped at :attr:`blend_cap` of the nearest cluster."""
        return cap_weights(clusters, weights, self.blend_cap)

    @classmethod
    def from_gains(cls, M_hat, N_hat, Kp, Kd, *, formulation: str, gravity_online: bool,
                   blend_cap=None) -> "ControllerDesign":  # fmt: skip
        """Build from nominal models (K,6,6), (K,6) and diagonal gains (K,6) in x coordinates.

        ``formulation`` is a key of :data:`aerogs_cli.core.registry.FORMULATIONS`
        (:class:`~aerogs_cli.core.errors.ConfigError` otherwise).
        """
        M_hat = np.asarray(M_hat, float)
        Kp = np.asarray(Kp, float)
        Kd = np.asarray(Kd, float)
        Kp_q, Kd_q = _formulation(formulation).q_gains(M_hat, Kp, Kd)
        cap = None if blend_cap is None else np.asarray(blend_cap, float)
        return cls(M_hat, np.asarray(N_hat, float), Kp_q, Kd_q, bool(gravity_online), formulation, cap)
