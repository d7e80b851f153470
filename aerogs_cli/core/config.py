"""Validated, frozen configuration models, loading and hashing.

A config file is TOML.  Each top-level table is one section; every section is a frozen
pydantic model that rejects unknown keys.  Defaults are the values of the paper setup
(Table 1, Table 2 and section 4.1) plus the project's documented choices.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AfterValidator, AllowInfNan, BaseModel, ConfigDict, Field, Strict, ValidationError, field_validator, model_validator

from ..laws.registry import check_controller_name
from .errors import ConfigError
from ..design.formulations import BIAS_MODELS, REGISTRY

__all__ = [
    "ModelConfig",
    "EnvelopeConfig",
    "SampleConfig",
    "ElbowConfig",
    "ClusterConfig",
    "BoundConfig",
    "SchedulerConfig",
    "TuneConfig",
    "SimulateConfig",
    "ValidateConfig",
    "ScenarioConfig",
    "ExecutionConfig",
    "Config",
    "load_config",
    "section_hash",
    "config_to_json",
]

# Every number of a config is checked at load: a float must be a finite number (TOML's
# ``inf`` and ``nan`` are refused) and an int a whole number (``"24"``, ``24.0`` and
# ``true`` are refused: strict mode); each field also has a physical range.
Real = Annotated[float, Strict(), AllowInfNan(False)]
Whole = Annotated[int, Strict()]
Flag = Annotated[bool, Strict()]
Text = Annotated[str, Strict()]
Pos = Annotated[Real, Field(gt=0)]
NonNeg = Annotated[Real, Field(ge=0)]
Seed = Annotated[Whole, Field(ge=0, le=2**32 - 1)]
Jobs = Annotated[Whole, Field(ge=1, le=256)]
#: kg, m, kg m^2, N (a generous physical range for a multirotor with an arm)
Mass = Annotated[Pos, Field(le=1e3)]
Length = Annotated[Pos, Field(le=100.0)]
Coord = Annotated[Real, Field(ge=-1e3, le=1e3)]  # a position (m) or an angle (rad)
Seconds = Annotated[NonNeg, Field(le=1e6)]


class _Section(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ModelConfig(_Section):
    """Physical constants of the UAV, the arm and the rotors (SI units).

    Attributes
    ----------
    m_uav : float
        UAV mass, kg.
    inertia_uav : tuple of 3 floats
        Principal inertia of the UAV about its centre of mass, kg m^2.
    r0 : tuple of 3 floats
        Position of joint 1 in the body frame, m.
    link1_length, link2_length : float
        Rod lengths, m.
    link1_mass, link2_mass : float
        Rod masses, kg.
    g : float
        Gravity, m/s^2.
    arm_length : float
        Rotor arm length L of the X configuration, m.
    k_psi : float
        Rotor drag-to-thrust ratio, m.
    thrust_min, thrust_max : float
        Per-rotor thrust limits, N.
    joint_torque_max : float
        Joint torque limit (symmetric), N m.
    """

    m_uav: Mass = 4.5
    inertia_uav: tuple[Mass, Mass, Mass] = (0.075, 0.075, 0.12)
    r0: tuple[Annotated[Real, Field(ge=-100, le=100)], Annotated[Real, Field(ge=-100, le=100)], Annotated[Real, Field(ge=-100, le=100)]] = (0.0, 0.0, -0.1)
    link1_length: Length = 0.2
    link1_mass: Mass = 0.3
    link2_length: Length = 0.3
    link2_mass: Mass = 0.45
    g: Annotated[Pos, Field(le=100.0)] = 9.81
    arm_length: Length = 0.5
    k_psi: Length = 0.016
    thrust_min: Annotated[NonNeg, Field(le=1e6)] = 0.0
    thrust_max: Annotated[Pos, Field(le=1e6)] = 30.0
    joint_torque_max: Annotated[Pos, Field(le=1e6)] = 20.0

    @model_validator(mode="after")
    def _check(self):
        if not self.thrust_min < self.thrust_max:
            raise ValueError("thrust_min must be below thrust_max")
        return self


HALF_PI = math.pi / 2


class EnvelopeConfig(_Section):
    """The flight envelope the design must cover: one declaration read by every stage.

    ``sample`` spans its joint range and velocity box, ``bound`` covers its velocity box
    by construction and calibrates on states drawn over it, ``validate`` draws its test
    set and Monte Carlo flights from it, and ``simulate`` reports time spent outside it.

    The envelope's distribution (used for calibration and test states): joint angles,
    rates, attitude and yaw uniform over their ranges; the gripper empty with probability
    ``empty_fraction``, otherwise a payload mass uniform on ``(0, mass_max]`` with each
    dimension uniform on ``[dims_low, dims_high]``.

    Attributes
    ----------
    joint_low, joint_high : float
        Range of both joint angles, rad.
    joint_rate : float
        Bound on ``|eps1_dot|``, ``|eps2_dot|``, rad/s (both signs).
    body_rate : float
        Bound on ``|phi_dot|``, ``|theta_dot|``, ``|psi_dot|``, rad/s.  Default 0.5 rad/s:
        the vehicle holds its horizontal position, so attitude moves only to reject the
        arm's reaction (the paper scenario and the Monte Carlo stay below 0.05 rad/s).
    z_rate : float
        Bound on ``|z_dot|``, m/s.
    attitude : float
        Bound on ``|phi|``, ``|theta|`` (roll and pitch near hover), rad.  Default 0.1 rad
        (5.7 deg).  Yaw and height do not enter the dynamics.
    mass_max : float
        Heaviest payload, kg (the empty gripper is always inside the envelope).
    empty_fraction : float
        Share of envelope states with an empty gripper.
    dims_low, dims_high : (a, b, c)
        Payload dimension ranges along link 2's axes, m.
    """

    joint_low: Annotated[Real, Field(ge=-math.pi, le=math.pi)] = -HALF_PI
    joint_high: Annotated[Real, Field(ge=-math.pi, le=math.pi)] = HALF_PI
    joint_rate: Annotated[NonNeg, Field(le=100.0)] = HALF_PI
    body_rate: Annotated[NonNeg, Field(le=100.0)] = 0.5
    z_rate: Annotated[NonNeg, Field(le=100.0)] = 0.5
    attitude: Annotated[Real, Field(ge=0, le=0.5)] = 0.1
    mass_max: Mass = 1.0
    empty_fraction: Annotated[Real, Field(ge=0, lt=1)] = 0.0625
    dims_low: tuple[Length, Length, Length] = (0.1, 0.02, 0.02)
    dims_high: tuple[Length, Length, Length] = (0.6, 0.08, 0.08)

    @model_validator(mode="after")
    def _check(self):
        if not self.joint_low < self.joint_high:
            raise ValueError("joint_low must be below joint_high")
        if any(h < lo for lo, h in zip(self.dims_low, self.dims_high)):
            raise ValueError("dims_high must not be below dims_low")
        return self

    @property
    def rates(self) -> tuple[float, ...]:
        """Half-widths of the velocity box ``[z_dot, phi_dot, theta_dot, psi_dot, eps1_dot, eps2_dot]``."""
        return (self.z_rate, self.body_rate, self.body_rate, self.body_rate, self.joint_rate, self.joint_rate)


class SampleConfig(_Section):
    """The training grid of the ``sample`` stage (paper section 4.1, refined).

    The joint grid spans the envelope's joint range.  Payloads are the empty gripper once,
    then every non-zero mass with every dimension set.

    Attributes
    ----------
    joint_grid : int
        Points per joint angle on the regular grid over the envelope's joint range.
    masses : list of float
        Payload masses, kg.  ``0`` is the empty gripper, sampled once (its dimensions do
        not matter and are stored as zero).  The default is denser at light payloads,
        where the mass-normalised dynamics change fastest.
    dimensions : list of (a, b, c)
        Payload dimension sets along link 2's axes, m.  The default is the product of
        the envelope's extremes and midpoint of ``a`` with the extremes of ``b`` and ``c``
        (compact and elongated, thin and thick payloads).
    velocity : {"box", "vectors"}
        ``box``: every sample is a configuration at rest and the bound covers the whole
        velocity box of the envelope by construction (the velocity part of N is a
        quadratic form in q_dot).  ``vectors`` (paper): ``n_velocities`` velocity vectors
        per configuration, the zero vector plus draws within the envelope's rates.
    n_velocities : int
        Velocity vectors per configuration (``vectors`` only).
    seed : int
        Seed of the velocity draw (``vectors`` only).
    """

    joint_grid: Annotated[Whole, Field(ge=2, le=1000)] = 21
    masses: tuple[Annotated[NonNeg, Field(le=1e3)], ...] = (
        0.0, 0.01, 0.025, 0.05, 0.075, 0.1, 0.14, 0.19, 0.25, 0.32, 0.4, 0.5, 0.62, 0.75, 0.87, 1.0,
    )  # fmt: skip
    dimensions: tuple[tuple[Length, Length, Length], ...] = tuple(
        (a, b, c) for a in (0.1, 0.35, 0.6) for b in (0.02, 0.08) for c in (0.02, 0.08)
    )
    velocity: Literal["box", "vectors"] = "box"
    n_velocities: Annotated[Whole, Field(ge=1, le=1000)] = 5
    seed: Seed = 0

    @field_validator("masses", "dimensions")
    @classmethod
    def _non_empty(cls, v):
        if len(v) == 0:
            raise ValueError("must not be empty")
        return v

    @model_validator(mode="after")
    def _check(self):
        if len(set(self.masses)) != len(self.masses):
            raise ValueError("masses must be distinct")
        return self


class ElbowConfig(_Section):
    """K sweep of the ``elbow`` stage (paper section 3.1, Fig. 4).

    Attributes
    ----------
    k_min, k_max, k_step : int
        The swept K values ``range(k_min, k_max + 1, k_step)`` (``k_max`` always included).
    rule : {"max-chord-smooth", "max-chord"}
        Elbow rule: the K whose normalised (K, SSE) point lies farthest below the chord
        joining the sweep's first and last points (the kneedle idea); ``-smooth`` applies
        it to a quadratic fit of log SSE against log K, which removes K-Means noise.
    method : {"full", "minibatch"}
        Plain K-Means per K, or mini-batch K-Means (faster, approximate).
    batch_size : int
        Mini-batch size.
    n_init : int
        K-Means restarts per K.
    seed : int
    n_jobs : int
        Worker processes for the sweep (results do not depend on it).
    """

    k_min: Annotated[Whole, Field(ge=1)] = 10
    k_max: Annotated[Whole, Field(ge=2)] = 500
    k_step: Annotated[Whole, Field(ge=1)] = 10
    rule: Literal["max-chord-smooth", "max-chord"] = "max-chord-smooth"
    method: Literal["full", "minibatch"] = "minibatch"
    batch_size: Annotated[Whole, Field(ge=64, le=10**7)] = 4096
    n_init: Annotated[Whole, Field(ge=1, le=1000)] = 1
    seed: Seed = 0
    n_jobs: Jobs = 2

    @model_validator(mode="after")
    def _check(self):
        if not self.k_min < self.k_max:
            raise ValueError("k_min must be below k_max")
        if len(self.k_values) < 3:
            raise ValueError("the sweep needs at least 3 K values")
        return self

    @property
    def k_values(self) -> tuple[int, ...]:
        ks = list(range(self.k_min, self.k_max + 1, self.k_step))
        if ks[-1] != self.k_max:
            ks.append(self.k_max)
        return tuple(ks)


class ClusterConfig(_Section):
    """K-Means partition of the samples (``cluster`` stage, paper section 3.1).

    Attributes
    ----------
    k : int or "elbow"
        Number of clusters, or the elbow stage's choice.
    features : {"inertia", "paper"}
        ``paper``: ``[vech(M), N]``.  ``inertia``: ``[vech(logm M), w_N * N_v]``, the
        log-Euclidean map of M (relative inertia change) plus weighted bias forces
        (``N_v = N - G`` when ``bound.bias = "gravity"``).
    w_n : float
        Weight of the bias-force features in the ``inertia`` map (0 drops them).
    n_init, max_iter : int
        K-Means restarts and iterations.
    seed : int
    """

    k: Annotated[Whole, Field(ge=1)] | Literal["elbow"] = 350
    features: Literal["inertia", "paper"] = "inertia"
    w_n: Annotated[NonNeg, Field(le=1e6)] = 0.3
    n_init: Annotated[Whole, Field(ge=1, le=1000)] = 1
    max_iter: Annotated[Whole, Field(ge=1, le=10**6)] = 300
    seed: Seed = 0

    @field_validator("k", mode="before")
    @classmethod
    def _k_kind(cls, v):
        if isinstance(v, str) and v != "elbow":
            raise ValueError(f'must be a whole number >= 1 or "elbow", got {v!r}')
        return v


class BoundConfig(_Section):
    """Local uncertainty bounds (``bound`` stage, paper eqs. 12-15, section 4.1).

    Attributes
    ----------
    formulation : str
        Which bound drives ``tune`` (every one is always stored): a key of
        :data:`aerogs_cli.design.formulations.REGISTRY` (``normalized``, ``paper``).
    bias : str
        A key of :data:`aerogs_cli.design.formulations.BIAS_MODELS`.
        ``gravity``: G is computed exactly online and ``N_hat`` covers the velocity terms;
        ``constant``: the whole of N is in the cluster's constant ``N_hat`` (paper).
    nominal : {"centered", "mean"}
        ``mean``: ``M_hat`` is the member mean (paper); ``centered``: scaled so that the
        spread of ``eig(M_i^-1 M_hat)`` is centred on 1.
    percentile : float
        Percentile over training members of the raw (training) bounds, %.
    gamma_m_target : float
        Multiplicative bound that the certifiable K must reach in every cluster.
    alpha, delta : float
        Calibration: with confidence ``1 - delta`` (over the calibration draw), at least
        ``1 - alpha`` of the envelope states the scheduler assigns to a cluster lie inside
        both of its calibrated bounds (split-conformal, per cluster, one rank per block at
        ``alpha / 2`` and ``delta / 2``).
    calibration_seed : int
        Seed of the calibration states (disjoint from training and from validate's test set).
    calibration_batch, calibration_max : int
        Calibration states are drawn in batches until every cluster holds enough of them
        for the guarantee, or ``calibration_max`` states have been drawn.
    n_jobs : int
        Worker processes scoring calibration batches at once (results do not depend on it).
    """

    formulation: str = "normalized"
    bias: str = "gravity"
    nominal: Literal["centered", "mean"] = "centered"
    percentile: Annotated[Real, Field(gt=0, le=100)] = 99.0
    gamma_m_target: Annotated[Pos, Field(le=1e3)] = 0.8
    alpha: Annotated[Real, Field(gt=0, lt=0.5)] = 0.01
    delta: Annotated[Real, Field(gt=0, lt=0.5)] = 0.05
    calibration_seed: Seed = 3
    calibration_batch: Annotated[Whole, Field(ge=100, le=5_000_000)] = 200_000
    calibration_max: Annotated[Whole, Field(ge=100, le=50_000_000)] = 2_000_000
    n_jobs: Jobs = 2

    @field_validator("formulation", "bias")
    @classmethod
    def _registered(cls, v, info):
        table = REGISTRY if info.field_name == "formulation" else BIAS_MODELS
        if v not in table:
            raise ValueError(f"must be one of {', '.join(repr(k) for k in table)}, got {v!r}")
        return v


Weight = Annotated[NonNeg, Field(le=1e6)]


class SchedulerConfig(_Section):
    """Online cluster lookup and blending (paper section 4.2, eqs. 19-21).

    Attributes
    ----------
    k_neighbors : int
        Clusters blended at each step.
    lookup : {"dynamics", "samples", "centroids"}
        ``centroids``: the nearest schedule centroids (paper).  ``samples``: the nearest
        training samples vote for their clusters (the first ``k_neighbors`` distinct
        clusters among the nearest samples; each at the distance of its nearest sample).
        ``dynamics``: the same vote in a key of what moves the dynamics: the joint angles,
        and the square roots of the payload mass and central inertias (velocities are
        left out: the bounds cover the velocity box).
    weights : tuple of 12 floats
        Per-variable weights of the normalised schedule vector
        ``[eps1, eps2, z_dot, phi_dot, theta_dot, psi_dot, eps1_dot, eps2_dot, m_p, a, b, c]``.
    eps : float
        Added to each distance before inverting it (eq. 19).
    n_candidates : int
        Nearest samples the ``samples`` lookup asks for first (it asks for more when they
        hold fewer than ``k_neighbors`` distinct clusters, so the result does not depend
        on it; 24 makes a second query rare on the paper grid).
    """

    k_neighbors: Annotated[Whole, Field(ge=1, le=1000)] = 4
    lookup: Literal["dynamics", "samples", "centroids"] = "dynamics"
    weights: tuple[Weight, Weight, Weight, Weight, Weight, Weight, Weight, Weight, Weight, Weight, Weight, Weight] = (
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
        1.0,
    )
    eps: Annotated[Pos, Field(le=1e3)] = 1e-6
    n_candidates: Annotated[Whole, Field(ge=1, le=10**5)] = 24

    @model_validator(mode="after")
    def _check(self):
        if not any(w > 0 for w in self.weights):
            raise ValueError("at least one schedule weight must be positive")
        return self


Gain = Annotated[Pos, Field(le=1e9)]


class TuneConfig(_Section):
    """Per-cluster robust PD tuning (``tune`` stage, paper section 3.2).

    Attributes
    ----------
    method : {"ga", "nsga2"}
        ``ga``: the paper's scalar fitness J with a batched genetic algorithm.
        ``nsga2``: NSGA-II (pymoo) over (rmse, effort) with mu as a constraint; the final
        point is the Pareto point of smallest J.
    kp_bounds, kd_bounds : (float, float)
        Gain ranges, searched in log space (1/s^2, 1/s).
    T : float
        Derivative filter time constant, s.
    e_tol : float
        Tracking error the additive residual may cause (robust-performance block), in
        the formulation's coordinates.
    beta_min : float
        Required robustness margin; mu must stay below ``1 / beta_min``.
    horizon : float
        Step-response horizon of the rmse and effort objectives, s.
    a1, a2, a3 : float
        Weights of J = a1 * rmse / rmse_ref + a2 * effort / effort_ref
        + a3 * max(0, mu - 1 / beta_min).
    reference_wn : float
        The reference design that normalises rmse and effort: uniform gains
        ``Kp = wn^2``, ``Kd = 2 wn`` (critically damped), rad/s.
    population, generations, elite : int
    crossover_prob, mutation_prob : float
        Crossover probability per pair; mutation probability per gene.
    mutation_sigma : float
        Gaussian mutation step as a fraction of each gene's log range.
    seed : int
        Cluster k uses ``seed + k``.
    n_jobs : int
        Worker processes over cluster chunks (results do not depend on it).
    chunk : int
        Clusters per batch and per checkpoint.
    n_grid, n_resonance, n_peaks : int
        Frequency grid of the mu peak during the search (log points on
        [w_min, w_max], points per axis around each resonance, refined local maxima).
    w_min, w_max : float
        Frequency range, rad/s.
    search_margin : float
        During the search mu must stay below ``(1 - search_margin) / beta_min``, so that
        the winner survives the denser grid of the reported mu; the final choice among
        the last population is made on that dense grid without margin.
    """

    method: Literal["ga", "nsga2"] = "ga"
    kp_bounds: tuple[Gain, Gain] = (10.0, 3000.0)
    kd_bounds: tuple[Gain, Gain] = (1.0, 200.0)
    T: Annotated[Pos, Field(le=10.0)] = 0.01
    e_tol: Annotated[Pos, Field(le=1e6)] = 0.1
    beta_min: Annotated[Pos, Field(le=1e3)] = 1.0
    horizon: Annotated[Pos, Field(le=1e3)] = 2.0
    a1: Annotated[NonNeg, Field(le=1e9)] = 1.0
    a2: Annotated[NonNeg, Field(le=1e9)] = 0.3
    a3: Annotated[NonNeg, Field(le=1e9)] = 100.0
    reference_wn: Annotated[Pos, Field(le=1e5)] = 20.0
    population: Annotated[Whole, Field(ge=4, le=10**5)] = 40
    generations: Annotated[Whole, Field(ge=1, le=10**5)] = 40
    elite: Annotated[Whole, Field(ge=0)] = 2
    crossover_prob: Annotated[Real, Field(ge=0, le=1)] = 0.9
    mutation_prob: Annotated[Real, Field(ge=0, le=1)] = 0.15
    mutation_sigma: Annotated[Pos, Field(le=100.0)] = 0.1
    seed: Seed = 0
    n_jobs: Jobs = 2
    chunk: Annotated[Whole, Field(ge=1, le=10**6)] = 50
    n_grid: Annotated[Whole, Field(ge=8, le=10**5)] = 80
    n_resonance: Annotated[Whole, Field(ge=0, le=1000)] = 5
    n_peaks: Annotated[Whole, Field(ge=0, le=1000)] = 3
    w_min: Annotated[Pos, Field(le=1e9)] = 1e-2
    w_max: Annotated[Pos, Field(le=1e9)] = 1e4
    search_margin: Annotated[Real, Field(ge=0, lt=0.5)] = 0.01

    @model_validator(mode="after")
    def _check(self):
        for name in ("kp_bounds", "kd_bounds"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"{name}: low must be below high")
        if not self.w_min < self.w_max:
            raise ValueError("w_min must be below w_max")
        if self.elite >= self.population:
            raise ValueError("elite must be smaller than population")
        return self


#: A closed-loop run: longer than a day is not a scenario (resource limits are checked too).
Duration = Annotated[Pos, Field(le=86400.0)]


class HoldRef(_Section):
    """Constant reference."""

    type: Literal["hold"] = "hold"
    value: Coord = 0.0


class SineRef(_Section):
    """``offset + amplitude * sin(frequency * t + phase)`` (frequency in rad/s)."""

    type: Literal["sine"] = "sine"
    amplitude: Coord = 0.0
    frequency: Annotated[NonNeg, Field(le=1e4)] = 1.0
    phase: Coord = 0.0
    offset: Coord = 0.0


class WaypointsRef(_Section):
    """A spline through ``(times, values)`` with zero end velocities; held outside.

    ``shape = "cubic"``: a clamped cubic spline (smooth acceleration, but it may overshoot
    its waypoints: ``simulate`` warns); ``"monotone"``: shape-preserving (PCHIP slopes,
    zero at the ends), never outside the range of two consecutive waypoints.
    """

    type: Literal["waypoints"] = "waypoints"
    times: tuple[Seconds, ...]
    values: tuple[Coord, ...]
    shape: Literal["cubic", "monotone"] = "cubic"

    @model_validator(mode="after")
    def _check(self):
        if len(self.times) < 2 or len(self.times) != len(self.values):
            raise ValueError("waypoints need at least 2 times and as many values")
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            raise ValueError("waypoint times must increase")
        return self


Reference = Annotated[HoldRef | SineRef | WaypointsRef, Field(discriminator="type")]


class PayloadEvent(_Section):
    """From time ``t`` (s) on, the gripper holds ``mass`` (kg) of size ``dims`` (m)."""

    t: Seconds = 0.0
    mass: Annotated[NonNeg, Field(le=1e3)] = 0.0
    dims: tuple[Annotated[NonNeg, Field(le=100.0)], Annotated[NonNeg, Field(le=100.0)], Annotated[NonNeg, Field(le=100.0)]] = (0.0, 0.0, 0.0)


class ScenarioConfig(_Section):
    """A closed-loop scenario (paper section 4.2 by default).

    Attributes
    ----------
    duration : float
        s.
    z, phi, theta, psi, eps1, eps2 : reference
        One reference per coordinate (m or rad): ``hold``, ``sine`` or ``waypoints``.
    payload : list of PayloadEvent
        Payload schedule; the first event must be at t = 0.
    initial : {"reference", "rest"}
        Start on the reference (position and velocity) or at rest at the reference position.
    """

    duration: Duration = 30.0
    z: Reference = HoldRef(value=1.0)
    phi: Reference = HoldRef()
    theta: Reference = HoldRef()
    psi: Reference = HoldRef()
    eps1: Reference = SineRef(amplitude=HALF_PI, frequency=1.0)
    eps2: Reference = SineRef(amplitude=HALF_PI, frequency=1.0)
    payload: tuple[PayloadEvent, ...] = (
        PayloadEvent(t=0.0, mass=0.1, dims=(0.1, 0.02, 0.02)),
        PayloadEvent(t=10.0, mass=0.5, dims=(0.4, 0.05, 0.05)),
        PayloadEvent(t=20.0, mass=1.0, dims=(0.6, 0.08, 0.08)),
    )
    initial: Literal["reference", "rest"] = "reference"

    @model_validator(mode="after")
    def _check(self):
        if not self.payload or self.payload[0].t != 0.0:
            raise ValueError("the payload schedule must start at t = 0")
        if any(b.t <= a.t for a, b in zip(self.payload, self.payload[1:])):
            raise ValueError("payload event times must increase")
        return self


#: N or N m
Force = Annotated[Real, Field(ge=-1e6, le=1e6)]


#: A registered controller's name (:mod:`aerogs_cli.laws.registry`)
ControllerName = Annotated[str, AfterValidator(check_controller_name)]


class SimulateConfig(_Section):
    """Closed-loop simulation on the true plant (``simulate`` stage, paper section 4.2).

    Attributes
    ----------
    controller : str
        A key of :data:`aerogs_cli.laws.registry.CONTROLLERS` (``scheduled``,
        ``hard-switch``, ``global``, ``computed-torque``, ``scheduled-c``). ``scheduled-c`` flies the exported C step (filter, law, actuation) of the
        scheduled design (software in the loop).
    engine : {"compiled", "python"}
        ``compiled``: plant and law in C (built with the system compiler on first use),
        scenarios in parallel threads; ``python``: the Python law on the Pinocchio plant
        (the reference; no compiler needed).  Both give the same results to rounding.
    plant_rate, control_rate : float
        RK4 rate of the plant and rate of the controller (zero-order hold), Hz.
    saturation : bool
        Clip rotor thrusts and joint torques to the model's limits.
    noise_q, noise_qd : float
        Standard deviation of Gaussian sensor noise on q (m, rad) and q_dot (m/s, rad/s).
    noise_seed : int
    delay_steps : int
        Measurement delay, control periods.
    declared_lag : float
        The declared payload switches this long after the true one, s.
    declared_mass_scale : float
        Declared payload mass = scale * true mass.
    disturbance : tuple of 6 floats
        Constant external generalised force added on [disturbance_start, disturbance_end), N and N m.
    disturbance_start, disturbance_end : float
        s.
    computed_torque_wn : float
        Natural frequency of the uniform gains of the computed-torque comparison, rad/s.
    divergence_error : float
        Tracking error (m or rad) beyond which the run is declared diverged.
    compare : tuple of str
        Controllers run by ``simulate --compare``.
    comparison : bool
        Run every controller of ``compare`` too (the ``--compare`` flag sets it).
    strict_envelope : bool
        Refuse a scenario whose reference leaves the envelope the design covers (the
        ``--strict-envelope`` flag sets it); otherwise ``simulate`` warns.
    """

    controller: ControllerName = "scheduled"
    engine: Literal["compiled", "python"] = "compiled"
    plant_rate: Annotated[Pos, Field(le=1e6)] = 2000.0
    control_rate: Annotated[Pos, Field(le=1e6)] = 500.0
    saturation: Flag = True
    noise_q: Annotated[NonNeg, Field(le=1e3)] = 0.0
    noise_qd: Annotated[NonNeg, Field(le=1e3)] = 0.0
    noise_seed: Seed = 0
    delay_steps: Annotated[Whole, Field(ge=0, le=10**6)] = 0
    declared_lag: Seconds = 0.0
    declared_mass_scale: Annotated[NonNeg, Field(le=1e3)] = 1.0
    disturbance: tuple[Force, Force, Force, Force, Force, Force] = (0.0,) * 6
    disturbance_start: Seconds = 0.0
    disturbance_end: Seconds = 0.0
    computed_torque_wn: Annotated[Pos, Field(le=1e5)] = 20.0
    divergence_error: Annotated[Pos, Field(le=1e3)] = 3.0
    compare: tuple[ControllerName, ...] = (
        "scheduled",
        "hard-switch",
        "global",
        "computed-torque",
    )
    comparison: Flag = False
    strict_envelope: Flag = False

    @model_validator(mode="after")
    def _check(self):
        ratio = self.plant_rate / self.control_rate
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError("plant_rate must be a whole multiple of control_rate")
        if self.disturbance_end < self.disturbance_start:
            raise ValueError("disturbance_end must not be before disturbance_start")
        return self


class ValidateConfig(_Section):
    """Independent checks of the design (``validate`` stage, paper section 4.2 and beyond).

    Attributes
    ----------
    dense_factor : int
        The dense recheck uses ``dense_factor`` times tune's log-grid and resonance points.
    n_critical : int
        Local maxima per cluster at which the general structured-singular-value routine
        recomputes the upper and lower bounds.
    envelope_samples, envelope_seed : int
        Fresh test states drawn over the envelope (never used for training or
        calibration) for the envelope coverage (scheduler's own lookup).
    mc_scenarios : int
        Closed-loop Monte Carlo runs.
    mc_duration : float
        Duration of each run, s (the payload switches once, at half time).
    mc_amplitude_min : float
        Smallest joint sine amplitude, rad (the largest is the sampled joint range).
    mc_noise_q, mc_noise_qd : float
        Sensor noise standard deviations (m, rad; m/s, rad/s).
    mc_seed : int
    n_jobs : int
        Worker processes for the Monte Carlo (results do not depend on it).
    min_beta : float
        Every cluster's dense beta must reach it.
    beta_rel_tol : float
        Largest allowed relative difference between tune's beta and the dense beta.
    min_envelope_coverage : float
        Smallest allowed share of test states inside both bounds of their top-1 cluster.
    min_mu_coverage : float
        Smallest allowed share of test states whose loop (top-1 and blended) has mu < 1
        at the state's actual error sizes.
    max_diverged : int
    max_joint_error, max_body_error : float
        Largest allowed |error| of the joints (rad) and of z, phi, theta, psi (m, rad)
        over all Monte Carlo runs.
    max_saturated_fraction : float
        Largest allowed fraction of time with an actuator at its limit, per run.
    """

    dense_factor: Annotated[Whole, Field(ge=1, le=1000)] = 10
    n_critical: Annotated[Whole, Field(ge=1, le=1000)] = 3
    envelope_samples: Annotated[Whole, Field(ge=1, le=5_000_000)] = 20000
    envelope_seed: Seed = 2
    mc_scenarios: Annotated[Whole, Field(ge=0, le=10**5)] = 100
    mc_duration: Duration = 30.0
    mc_amplitude_min: Annotated[NonNeg, Field(le=math.pi)] = 0.2
    mc_noise_q: Annotated[NonNeg, Field(le=1e3)] = 1e-3
    mc_noise_qd: Annotated[NonNeg, Field(le=1e3)] = 1e-2
    mc_seed: Seed = 0
    n_jobs: Jobs = 2
    min_beta: Annotated[Pos, Field(le=1e3)] = 1.0
    beta_rel_tol: Annotated[Real, Field(ge=0, le=1e3)] = 0.02
    min_envelope_coverage: Annotated[Real, Field(ge=0, le=1)] = 0.99
    min_mu_coverage: Annotated[Real, Field(ge=0, le=1)] = 0.999
    max_diverged: Annotated[Whole, Field(ge=0)] = 0
    max_joint_error: Annotated[Pos, Field(le=1e3)] = 0.25
    max_body_error: Annotated[Pos, Field(le=1e3)] = 0.1
    max_saturated_fraction: Annotated[Real, Field(ge=0, le=1)] = 0.05


class ExecutionConfig(_Section):
    """Where the stages' parallel maps run (elbow's K values, tune's cluster chunks,
    validate's dense-beta chunks and Monte Carlo batches).  No stage depends on this
    section: changing it never makes an artifact stale, and every backend gives the
    same artifacts bit for bit.

    Attributes
    ----------
    backend : {"local", "dask"}
        ``local``: joblib worker processes on this host.  ``dask``: a Dask
        ``distributed`` cluster, the one at ``address`` or, without one, a
        ``LocalCluster`` of ``dask_workers`` processes on 127.0.0.1 started for the run.
    n_jobs : int, optional
        Local worker processes for every stage; when unset each stage's own ``n_jobs``
        (``[elbow]``, ``[tune]``, ``[validate]``) applies.  Ignored by ``dask``.
    threads_per_worker : int, optional
        BLAS threads per task; unset: ``host cores // n_jobs`` locally, 1 on Dask.
    address : str, optional
        Scheduler address, ``tcp://host:8786`` or ``tls://host:8786``.  The
        ``--scheduler`` option, then the ``AEROGS_SCHEDULER`` environment variable,
        take precedence (either selects the ``dask`` backend).
    dask_workers : int
        Worker processes of the LocalCluster started when ``dask`` has no address.
    connect_timeout : float
        Seconds to wait for the scheduler when connecting, and to wait for it to come
        back after a lost connection before the stage stops, s.
    tls_ca_file, tls_cert, tls_key : str, optional
        PEM files for mutual TLS (CA, this client's certificate and its key; the key may
        be inside the certificate file).  ``AEROGS_TLS_CA_FILE``, ``AEROGS_TLS_CERT``,
        ``AEROGS_TLS_KEY`` take precedence.  Required by a ``tls://`` address.
    allow_insecure : bool
        Allow a plain ``tcp://`` scheduler on another host (Dask moves pickled code:
        anyone who reaches an unauthenticated scheduler can run code on its workers and
        send pickles to this client).  Loopback addresses are always allowed.
    """

    # strict like every other section (``"yes"`` is not true, ``"2"`` not 2): a security
    # setting above all
    backend: Literal["local", "dask"] = "local"
    n_jobs: Annotated[Whole, Field(ge=1, le=1024)] | None = None
    threads_per_worker: Annotated[Whole, Field(ge=1, le=1024)] | None = None
    address: Annotated[Text, Field(min_length=1, max_length=512)] | None = None
    dask_workers: Annotated[Whole, Field(ge=1, le=1024)] = 2
    connect_timeout: Annotated[Real, Field(gt=0, le=3600)] = 20.0
    tls_ca_file: Annotated[Text, Field(min_length=1, max_length=4096)] | None = None
    tls_cert: Annotated[Text, Field(min_length=1, max_length=4096)] | None = None
    tls_key: Annotated[Text, Field(min_length=1, max_length=4096)] | None = None
    allow_insecure: Flag = False


# --------------------------------------------------------------------------------------
# root model, loading and hashing
# --------------------------------------------------------------------------------------


class Config(_Section):
    """The whole validated configuration: one attribute per TOML table."""

    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)

    model: ModelConfig = ModelConfig()
    envelope: EnvelopeConfig = EnvelopeConfig()
    sample: SampleConfig = SampleConfig()
    elbow: ElbowConfig = ElbowConfig()
    cluster: ClusterConfig = ClusterConfig()
    bound: BoundConfig = BoundConfig()
    scheduler: SchedulerConfig = SchedulerConfig()
    tune: TuneConfig = TuneConfig()
    # TOML table [validate]; the attribute is ``validation`` (pydantic's BaseModel has a ``validate``)
    validation: ValidateConfig = Field(default=ValidateConfig(), alias="validate")
    simulate: SimulateConfig = SimulateConfig()
    scenario: ScenarioConfig = ScenarioConfig()
    execution: ExecutionConfig = ExecutionConfig()

    @model_validator(mode="after")
    def _consistent(self):
        # checks across sections (each message starts with the field it names)
        n = sample_count(self.sample)
        if self.elbow.k_max > n:
            raise ValueError(f"elbow.k_max: {self.elbow.k_max} is more than the {n} samples of [sample]"
                             " (joint_grid^2 x payloads, x n_velocities for vector sampling)")  # fmt: skip
        if self.cluster.k != "elbow" and self.cluster.k > n:
            raise ValueError(f"cluster.k: {self.cluster.k} is more than the {n} samples of [sample]")
        k = self.elbow.k_min if self.cluster.k == "elbow" else self.cluster.k
        if self.scheduler.k_neighbors > k:
            raise ValueError(f"scheduler.k_neighbors: {self.scheduler.k_neighbors} is more than the {k} clusters")
        period = 1.0 / self.simulate.control_rate
        for name, d in (("scenario.duration", self.scenario.duration), ("validate.mc_duration", self.validation.mc_duration)):
            if d < 2 * period:
                raise ValueError(f"{name}: {d:g} s is shorter than two control periods (2 / simulate.control_rate = {2 * period:g} s)")
        return self


def sample_count(s: SampleConfig) -> int:
    """Samples of the ``sample`` grid (before invalid ones are dropped)."""
    payloads = sum(1 if m == 0.0 else len(s.dimensions) for m in s.masses)
    return s.joint_grid**2 * payloads * (s.n_velocities if s.velocity == "vectors" else 1)


#: pydantic's names of union members in an error location (not TOML keys)
_UNION_TAGS = {"hold", "sine", "waypoints"}


def _where(loc) -> str:
    """A pydantic error location as the dotted TOML key (``tune.kp_bounds[1]``)."""
    parts: list[str] = []
    for p in loc:
        if isinstance(p, int):
            if parts:
                parts[-1] += f"[{p}]"
        elif p in _UNION_TAGS or "[" in p or "-" in p:
            continue
        else:
            parts.append(p)
    return toml_name(".".join(parts))


def _describe(value) -> str:
    if isinstance(value, str):
        return f"{value!r} (a quoted string)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


#: Keys that moved or were replaced in aerogs 0.2: ``(section, key) -> hint``.
MOVED_KEYS = {
    ("sample", "joint_low"): "moved to [envelope] joint_low",
    ("sample", "joint_high"): "moved to [envelope] joint_high",
    ("sample", "max_z_rate"): "moved to [envelope] z_rate",
    ("sample", "max_attitude_rate"): "moved to [envelope] body_rate",
    ("sample", "max_joint_rate"): "moved to [envelope] joint_rate",
    ("bound", "coverage_samples"): "replaced by the calibration: [bound] calibration_batch, calibration_max",
    ("bound", "coverage_seed"): "replaced by [bound] calibration_seed",
    ("validate", "coverage_samples"): "renamed [validate] envelope_samples",
    ("validate", "coverage_seed"): "renamed [validate] envelope_seed",
    ("validate", "max_coverage_exceed"): "replaced by [validate] min_envelope_coverage",
}


def _suggest(loc) -> str:
    """`` (did you mean x?)`` for a misspelt key of a section, or where a moved key went."""
    import difflib

    if len(loc) != 2 or not isinstance(loc[1], str):
        return ""
    moved = MOVED_KEYS.get((str(loc[0]), loc[1]))
    if moved:
        return f" ({moved})"
    section = "validation" if loc[0] == "validate" else loc[0]
    field = Config.model_fields.get(section)
    model = getattr(field, "annotation", None)
    names = list(getattr(model, "model_fields", {}))
    close = difflib.get_close_matches(loc[1], names, n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def _message(e: dict) -> str:
    """One validation error as ``field: problem, got value``."""
    kind, loc, msg, value = e["type"], e["loc"], e["msg"], e.get("input")
    where = _where(loc)
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    scalar = not isinstance(value, (dict, list, tuple))
    if kind == "extra_forbidden":
        keys = list(Config.model_fields) + ["validate"]
        if len(loc) == 1:
            return f"{where}: unknown section (sections: {', '.join(k for k in keys if k != 'validation')})"
        return f"{where}: unknown key{_suggest(loc)}"
    if kind == "int_type":
        msg = "must be a whole number (no quotes, no decimal point)"
    elif kind == "float_type":
        msg = "must be a number (no quotes)"
    elif kind == "bool_type":
        msg = "must be true or false (no quotes)"
    elif kind == "finite_number":
        msg = "must be a finite number (not inf or nan)"
    else:
        msg = msg.replace("Input should be", "must be")
    if kind.endswith("_type") or kind in {"finite_number", "literal_error"} or kind.startswith(("greater", "less")):
        if scalar:
            msg += f", got {_describe(value)}"
    if not where:  # a check across sections: the message names its field
        return msg
    return f"{where}: {msg}"


def validation_message(err: ValidationError) -> str:
    """The first error of a validation as one line in TOML terms (``tune.population: ...``)."""
    errors = err.errors()
    extra = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return _message(errors[0]) + extra


def _format_error(path: Path, err: ValidationError) -> str:
    return f"invalid config {path}: {validation_message(err)}"


def load_config(path: str | Path) -> Config:
    """Read, validate and freeze a TOML config file.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        The file is missing or unreadable, is not TOML, or fails validation.  The
        message is one line naming the file, the field and the problem.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(f"config {path} is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config {path} is not valid TOML: {exc}") from None
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_error(path, exc)) from None


def config_to_json(cfg: BaseModel) -> str:
    """Canonical JSON of a config or section (sorted keys, no spaces)."""
    return json.dumps(cfg.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))


def _lookup(cfg: Config, name: str, ignore: tuple[str, ...] = ()):
    obj = cfg
    for part in name.split("."):
        obj = getattr(obj, part)
    if not isinstance(obj, BaseModel):
        return obj
    data = obj.model_dump(mode="json")
    for field in ignore:
        sec, _, key = field.rpartition(".")
        if sec == name:
            data.pop(key, None)
    return data


def toml_name(name: str) -> str:
    """The TOML spelling of a section or dotted field (``validation`` is ``[validate]``)."""
    head, dot, rest = name.partition(".")
    return ("validate" if head == "validation" else head) + dot + rest


def section_hash(cfg: Config, sections: tuple[str, ...], ignore: tuple[str, ...] = ()) -> str:
    """SHA-256 of the canonical JSON of the named sections or fields of ``cfg``.

    A name is a section (``"sample"``) or a dotted field (``"bound.bias"``), so that a
    stage can depend on exactly the values it reads; ``ignore`` drops fields of those
    sections that do not change results (``"tune.n_jobs"``).
    """
    payload = {name: _lookup(cfg, name, ignore) for name in sections}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()
