"""A finished design as a Python object: load a design folder, query it, step its controller.

A design folder (the artifacts of ``sample`` .. ``tune``) is self-describing: every
artifact records the validated config it was made with, so :func:`load_design` needs
nothing but the folder.  The object answers the questions a user asks of a design:

>>> d = load_design("artifacts/paper")                         # doctest: +SKIP
>>> nb = d.neighbours(schedule)          # clusters and blend weights, (n, k) each
>>> c = d.cluster(nb.clusters[0, 0])     # nominal model, bounds, gains of one cluster
>>> fc = d.flight_controller()           # filter + law + actuation, one call per step
>>> step = fc.step(q, qd, q_des, qd_des, qdd_des, payload)

Everything a controller is built from comes from the folder: the nominal models and
nominal scale (``clusters.h5``, ``bounds.h5``), the formulation and the filter constant
(``gains.h5``), the bias model (``bounds.h5``) and the scheduler settings and model
constants recorded with the gains.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..airframe import airframe
from ..artifacts import Artifact
from ..artifacts.store import PLACEHOLDER_CONFIG
from ..core.config import Config, EnvelopeConfig, ModelConfig, SchedulerConfig
from ..airframe.actuation import Actuation
from ..core.errors import ArtifactError, InputError
from ..core.registry import CONTROLLERS
from .check import DESIGN_STAGES, DesignCheck, check_design
from .online import FlightController
from .constants import ControllerDesign
from .scheduler import Neighbours, ScheduleLookup
from .formulations import bias_model
from .tuning import nominal_inertia

__all__ = ["ClusterModel", "Design", "load_design", "design_of"]

@dataclass(frozen=True)
class ClusterModel:
    """One cluster of a design.

    Attributes
    ----------
    index : int
    M_hat : ndarray, shape (6, 6)
        Nominal inertia as the law uses it (member mean times nominal scale).
    N_hat : ndarray, shape (6,)
        Nominal bias as the law uses it (velocity part when gravity is online), N and N m.
    gamma_m : float
        Calibrated multiplicative bound (1).
    gamma_a : float
        Calibrated additive bound (formulation's units).
    Kp, Kd : ndarray, shape (6,)
        Diagonal gains in the formulation's coordinates (1/s^2, 1/s).
    Kp_q, Kd_q : ndarray, shape (6, 6)
        The same gains in q space.
    beta : float
        Robustness margin recorded by ``tune`` (>= 1: certified).
    members : int
        Training configurations of the cluster.
    """

    index: int
    M_hat: np.ndarray
    N_hat: np.ndarray
    gamma_m: float
    gamma_a: float
    Kp: np.ndarray
    Kd: np.ndarray
    Kp_q: np.ndarray
    Kd_q: np.ndarray
    beta: float
    members: int


class Design:
    """A finished design read from its folder (use :func:`load_design`).

    Attributes
    ----------
    folder : Path
    config : Config
        The config recorded by ``tune`` (what the design was made with).
    model : ModelConfig
    airframe : Airframe
        The vehicle (``[airframe]``; the paper's is ``[model]``).
    envelope : EnvelopeConfig
        The flight envelope the design covers.
    law : ControllerDesign
        Per-cluster constants of the scheduled law.
    M_hat_mean : ndarray, shape (K, 6, 6)
        Member-mean nominal inertia (``clusters.h5``, before the nominal scale).
    N_hat_b : ndarray, shape (K, 6)
        Nominal bias in the bias model (``N_hat_velocity`` when gravity is online).
    nominal_scale : ndarray, shape (K,)
        The bound stage's scale of the nominal inertia (``law.M_hat = nominal_scale M_hat_mean``).
    formulation : str
    gravity_online : bool
    T : float
        Derivative filter time constant, s.
    e_tol : float
        Tracking error bound of the robust-performance block.
    gamma_m, gamma_a, beta : ndarray, shape (K,)
    Kp, Kd : ndarray, shape (K, 6)
    artifacts : dict of str to Artifact
        The design's artifacts by stage.
    """

    @property
    def cfg(self) -> Config:
        """Alias of :attr:`config`."""
        return self.config

    def __init__(self, folder: Path, artifacts: dict[str, Artifact], check: DesignCheck | None = None):
        self.folder = Path(folder)
        self.artifacts = artifacts
        self.check = check
        s, c, b, g = (artifacts[x] for x in DESIGN_STAGES)
        self.config = _flight_config(artifacts) if check is not None else _recorded_config(g)
        self.model = self.config.model
        self.airframe = airframe(self.config)
        self.envelope = self.config.envelope
        self.formulation = str(g.attrs["formulation"])
        bias = bias_model(str(b.attrs["bias"]))
        self.gravity_online = bias.gravity_online
        self.T = float(g.attrs["T"])
        self.e_tol = float(g.attrs["e_tol"])
        self.gamma_m, self.gamma_a = b["gamma_m"], b["gamma_a"]
        self.beta = g["beta"]
        self.Kp, self.Kd = g["Kp"], g["Kd"]
        self.M_hat_mean, self.nominal_scale = c["M_hat"], b["nominal_scale"]
        self.N_hat_b = bias.nominal_bias(c["N_hat"], c["N_hat_velocity"])
        self.law = ControllerDesign.from_gains(
            nominal_inertia(self.M_hat_mean, self.nominal_scale), self.N_hat_b, self.Kp, self.Kd,
            formulation=self.formulation, gravity_online=self.gravity_online, blend_cap=g["blend_cap"],
        )  # fmt: skip
        self._counts = c["counts"]

    @property
    def uncertified(self) -> str:
        """Why the design is not certified ("" when it is; read by :func:`load_design`)."""
        if self.check is None:
            return "not checked (read as a stage's inputs)"
        return "" if self.check.refusal is None else str(self.check.refusal)

    @property
    def hint(self) -> str:
        """`` -c CONFIG --artifacts DIR`` that remakes this design (its recorded config file)."""
        return self.check.hint if self.check is not None else f" -c {PLACEHOLDER_CONFIG} --artifacts {self.folder}"

    @property
    def n_clusters(self) -> int:
        return self.law.n_clusters

    def lookup(self, k: int | None = None, *, scheduler: SchedulerConfig | None = None) -> ScheduleLookup:
        """The scheduler's lookup with ``k`` neighbours (default: the scheduler's ``k_neighbors``).

        Parameters
        ----------
        k : int, optional
        scheduler : SchedulerConfig, optional
            Lookup settings chosen at flight time (default: the design's recorded ones).
        """
        sc = self.config.scheduler if scheduler is None else scheduler
        s, c = self.artifacts["sample"], self.artifacts["cluster"]
        return ScheduleLookup(
            s.attrs["schedule_low"], s.attrs["schedule_high"], c["schedule_centroids"], sc.weights,
            lookup=sc.lookup, k=sc.k_neighbors if k is None else int(k), eps=sc.eps,
            samples_schedule=s["schedule"], labels=c["labels"], n_candidates=sc.n_candidates,
        )  # fmt: skip

    def neighbours(self, schedule, k: int | None = None) -> Neighbours:
        """Clusters (nearest first) and blend weights for raw schedule vectors.

        Parameters
        ----------
        schedule : array_like, shape (n, 12) or (12,)
            ``[eps1, eps2, q_dot (6), m_p, a, b, c]`` in SI units.
        """
        sched = np.atleast_2d(np.asarray(schedule, dtype=float))
        if sched.shape[-1] != 12 or not np.all(np.isfinite(sched)):
            raise InputError(f"schedule vectors must be finite with 12 entries, got shape {np.shape(schedule)}")
        return self.lookup(k).query(sched)

    def cluster(self, index: int) -> ClusterModel:
        """Nominal model, bounds and gains of one cluster."""
        k = int(index)
        if not 0 <= k < self.n_clusters:
            raise InputError(f"cluster {index} does not exist (0 .. {self.n_clusters - 1})")
        d = self.law
        return ClusterModel(k, d.M_hat[k], d.N_hat[k], float(self.gamma_m[k]), float(self.gamma_a[k]),
                            self.Kp[k], self.Kd[k], d.Kp_q[k], d.Kd_q[k], float(self.beta[k]),
                            int(self._counts[k]))  # fmt: skip

    def controller(self, name: str = "scheduled", cfg: Config | None = None):
        """A control law of the design by name (``BuiltController``: law, k, note, T).

        Parameters
        ----------
        name : str
        cfg : Config, optional
            Flight-time choices only (``[scheduler]``, ``simulate.computed_torque_wn``);
            the law's constants always come from the design.  Default: the recorded config.
        """
        entry = CONTROLLERS.lookup(name, InputError)
        return entry(self, self.config if cfg is None else cfg)

    def flight_controller(self, name: str = "scheduled", *, control_rate: float | None = None,
                          saturation: bool | None = None) -> FlightController:  # fmt: skip
        """The online controller to step: velocity filter, law, ``B^-1``, allocation, saturation.

        Parameters
        ----------
        control_rate : float, optional
            Hz (default: the design's ``[simulate] control_rate``).
        saturation : bool, optional
            Clip to the actuator limits (default: the design's ``[simulate] saturation``).
        """
        sim = self.config.simulate
        rate = sim.control_rate if control_rate is None else float(control_rate)
        if not (np.isfinite(rate) and rate > 0):
            raise InputError(f"control_rate must be a positive number of Hz, got {control_rate}")
        sat = sim.saturation if saturation is None else bool(saturation)
        return FlightController(self.controller(name).controller, Actuation(self.airframe, sat), self.T, 1.0 / rate)


def _flight_config(arts: dict[str, Artifact]) -> Config:
    """The config the flight code is made of: ``validation.h5``'s (it declares the model,
    envelope, scheduler and the control rate, saturation and engine it flew), else
    ``gains.h5``'s; the airframe (``[model]``, ``[envelope]``) is always ``samples.h5``'s
    (the design identity check makes them equal when the design is certified)."""
    base = arts.get("validate", arts["tune"])
    cfg = _recorded_config(base)
    sample = _recorded_config(arts["sample"])
    if cfg.model == sample.model and cfg.envelope == sample.envelope:
        return cfg
    return cfg.model_copy(update={"model": sample.model, "envelope": sample.envelope})


def _recorded_config(art: Artifact) -> Config:
    try:
        return Config.model_validate(json.loads(art.attrs["config_json"]))
    except (ValueError, TypeError, KeyError) as exc:  # pydantic's ValidationError is a ValueError
        hint = f" -c {PLACEHOLDER_CONFIG} --artifacts {Path(art.path).parent}"
        raise ArtifactError(f"{art.path} records a config this aerogs cannot read ({type(exc).__name__}): "
                            f"remake the design with `aerogs run{hint}` ({PLACEHOLDER_CONFIG}: its config)") from None


def load_design(folder: str | Path, *, allow_uncertified: bool = False) -> Design:
    """Read a design folder (``samples.h5``, ``clusters.h5``, ``bounds.h5``, ``gains.h5``
    and ``validation.h5``), checked by the one design-identity rule
    (:func:`aerogs_cli.design.check.check_design`).

    Parameters
    ----------
    allow_uncertified : bool
        Accept a design that is not validated, whose validation checked other files or
        another config, or whose validation failed; the reason is then
        :attr:`Design.uncertified`.  A folder that is not one design is always refused.

    Raises
    ------
    ArtifactError
        The folder or a file is missing, damaged or of another schema.
    InconsistentDesign
        The artifacts are not one design (an artifact was made from inputs other than the
        ones in the folder, or two were made with different values of a shared section).
    UncertifiedDesign, FailedDesign
        Not certified (unless ``allow_uncertified``).
    """
    check = check_design(folder)
    if check.refusal is not None and not allow_uncertified:
        raise check.refusal
    return Design(check.folder, check.artifacts, check=check)


def design_of(samples: Artifact, clusters: Artifact, bounds: Artifact, gains: Artifact) -> Design:
    """A :class:`Design` of four artifacts already read (a stage's inputs).

    Unlike :func:`load_design` it does not check that they are one design: a stage's
    inputs are checked for staleness before its builder runs.
    """
    arts = dict(zip(DESIGN_STAGES, (samples, clusters, bounds, gains)))
    return Design(Path(gains.path).parent, arts)
