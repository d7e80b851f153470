"""Every constant of the online law as flat tables: per-cluster law, lookup, model, actuation.

:func:`law_tables` turns a Python controller (``ScheduledController`` or
``ComputedTorque``, built by :meth:`aerogs_cli.design.folder.Design.controller`) into
:class:`LawTables`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.config import ModelConfig
from ..airframe.allocation import allocation_matrix, allocation_matrix_inverse
from .lookup import LookupTables, lookup_tables
from .model_tables import ModelTables

__all__ = ["LawTables", "law_tables", "model_params", "filter_alpha", "read_design_artifacts"]


@dataclass(frozen=True)
class LawTables:
    """Constants of one online law (K clusters; K = 0 for computed torque).

    Attributes
    ----------
    kind : {"scheduled", "computed-torque"}
    M_hat, Kp, Kd : ndarray, shape (K, n, n)
        Nominal inertia and q-space gain matrices (n degrees of freedom, :attr:`n`).
    symmetric : bool
        All three are symmetric (to 1e-14 relative): the C tables then hold their upper
        triangles (n(n+1)/2 of n^2 entries).
    N_hat : ndarray, shape (K, n)
    gravity_online : bool
    lookup : LookupTables or None
    params : ndarray, shape (12,)
        ``[m_uav, Ix, Iy, Iz, r0x, r0y, r0z, L1, m1, L2, m2, g]`` (kg, kg m^2, m, m/s^2).
    alloc, alloc_inv : ndarray, shape (4, r) and (r, 4)
        Rotor thrusts to ``[T_sum, tau_B]`` and its minimum-norm inverse.
    thrust_min, thrust_max, joint_torque_max : float
        N, N, N m.
    joint_torque_limits : ndarray, shape (n - 4,), optional
        One torque limit per arm joint, N m (then ``joint_torque_max`` is their largest);
        None: ``joint_torque_max`` for every joint.
    saturation : bool
    alpha : float
        Velocity filter gain per control step, ``1 - exp(-dt / T)``.
    ct_gains : tuple of float
        ``(kp, kd)`` of computed torque (1/s^2, 1/s); unused otherwise.
    model : ModelTables or None
        The airframe's model tables: gravity online, computed torque and the compiled
        loop's plant then come from the C rigid-body algorithms over them; None: the paper
        airframe's generated dynamics (from ``params``).
    blend_cap : ndarray, shape (K,), or None
        The certified cap on the weight of the clusters after the nearest (None: no cap).
    """

    kind: str
    M_hat: np.ndarray
    N_hat: np.ndarray
    Kp: np.ndarray
    Kd: np.ndarray
    gravity_online: bool
    lookup: LookupTables | None
    params: np.ndarray
    alloc: np.ndarray
    alloc_inv: np.ndarray
    thrust_min: float
    thrust_max: float
    joint_torque_max: float
    saturation: bool
    alpha: float
    ct_gains: tuple[float, float] = (0.0, 0.0)
    model: ModelTables | None = None
    joint_torque_limits: np.ndarray | None = None
    blend_cap: np.ndarray | None = None

    @property
    def symmetric(self) -> bool:
        mats = [np.asarray(m) for m in (self.M_hat, self.Kp, self.Kd)]
        return all(np.max(np.abs(m - m.transpose(0, 2, 1)), initial=0.0) <= 1e-14 * np.max(np.abs(m), initial=0.0)
                   for m in mats)  # fmt: skip

    def packed(self, name: str) -> np.ndarray:
        """``M_hat``, ``Kp`` or ``Kd`` as the C tables hold it: (K, n(n+1)/2) upper
        triangles if :attr:`symmetric`, else (K, n^2)."""
        m = np.asarray(getattr(self, name))
        n = self.n
        if self.symmetric:
            iu = np.triu_indices(n)
            return m[:, iu[0], iu[1]]
        return m.reshape(len(m), n * n)

    @property
    def n(self) -> int:
        """Degrees of freedom (``M_hat`` is K x n x n; the C law's ``AEROGS_N``)."""
        return int(np.shape(self.M_hat)[1])

    @property
    def n_rotors(self) -> int:
        """Rotors r (``alloc`` is 4 x r)."""
        return int(np.shape(self.alloc)[1])

    @property
    def k(self) -> int:
        return 0 if self.lookup is None else self.lookup.k

    @property
    def n_clusters(self) -> int:
        return len(self.M_hat)


def model_params(model: ModelConfig) -> np.ndarray:
    """The airframe constants of the generated code, shape (12,)."""
    return np.array([model.m_uav, *model.inertia_uav, *model.r0, model.link1_length, model.link1_mass,
                     model.link2_length, model.link2_mass, model.g], float)  # fmt: skip


def filter_alpha(T: float, dt: float) -> float:
    """Gain of the exactly discretised filter ``1/(T s + 1)`` at period ``dt`` (as FlightController)."""
    return float(1.0 - np.exp(-dt / T))


def law_tables(controller, model: ModelConfig, *, saturation: bool, T: float, dt: float,
               samples_schedule=None, labels=None, model_tables: ModelTables | None = None) -> LawTables:  # fmt: skip
    """Tables of a Python law.

    Parameters
    ----------
    controller : ScheduledController or ComputedTorque
    model : ModelConfig or Airframe
        The paper airframe's constants (generated dynamics), or an airframe: a URDF
        airframe brings its model tables, rotors and limits
        (:mod:`.airframe_tables`).
    saturation : bool
    T, dt : float
        Derivative filter time constant and control period, s.
    samples_schedule, labels : ndarray, optional
        Training schedule (n, 12) and labels (n,), for a samples lookup.
    model_tables : ModelTables, optional
        The airframe's tables (see :attr:`LawTables.model`); default: generated dynamics.
    """
    from ..laws.base import ComputedTorque, ScheduledController

    kind = getattr(model, "kind", None)
    if kind is not None and kind != "paper":  # an airframe with its own model tables and rotors
        from .airframe_tables import airframe_actuation, airframe_model_tables

        actuation = airframe_actuation(model)  # refuses what the C law cannot fly first
        tables = model_tables if model_tables is not None else airframe_model_tables(model)
        common = dict(params=np.zeros(12), saturation=bool(saturation), alpha=filter_alpha(T, dt), model=tables,
                      **actuation)  # fmt: skip
    else:
        model = getattr(model, "model", model)  # the paper airframe's [model] constants
        common = dict(params=model_params(model), alloc=allocation_matrix(model),
                      alloc_inv=allocation_matrix_inverse(model), thrust_min=float(model.thrust_min),
                      thrust_max=float(model.thrust_max), joint_torque_max=float(model.joint_torque_max),
                      saturation=bool(saturation), alpha=filter_alpha(T, dt), model=model_tables)  # fmt: skip
    if isinstance(controller, ComputedTorque):
        n = tables.n if kind is not None and kind != "paper" else 6
        z3, z2 = np.zeros((0, n, n)), np.zeros((0, n))
        return LawTables(kind="computed-torque", M_hat=z3, N_hat=z2, Kp=z3, Kd=z3, gravity_online=False, lookup=None,
                         ct_gains=(float(controller.kp), float(controller.kd)), **common)  # fmt: skip
    if not isinstance(controller, ScheduledController):
        raise TypeError(f"no C tables for {type(controller).__name__}")
    d = controller.design
    lk = lookup_tables(controller.lookup, samples_schedule=samples_schedule, labels=labels)
    return LawTables(kind="scheduled", M_hat=np.asarray(d.M_hat, float), N_hat=np.asarray(d.N_hat, float),
                     Kp=np.asarray(d.Kp_q, float), Kd=np.asarray(d.Kd_q, float), gravity_online=bool(d.gravity_online),
                     lookup=lk, blend_cap=None if d.blend_cap is None else np.asarray(d.blend_cap, float),
                     **common)  # fmt: skip


def read_design_artifacts(folder: Path) -> dict:
    """The artifacts a law needs from a finished design folder (samples, clusters, bounds,
    gains), read and checked to be one design by :func:`aerogs_cli.design.folder.load_design`
    (certified or not: this reads a law to compare or time it; what flies or ships goes
    through ``load_design`` without ``allow_uncertified``).

    Raises
    ------
    ArtifactError
        A file is missing or damaged, or the files are not one design.
    """
    from ..design.check import DESIGN_STAGES
    from ..design.folder import load_design

    arts = load_design(folder, allow_uncertified=True).artifacts
    return {k: arts[s] for k, s in zip(("samples", "clusters", "bounds", "gains"), DESIGN_STAGES)}

