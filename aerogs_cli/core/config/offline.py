"""The offline design's sections: ``[sample]``, ``[elbow]``, ``[cluster]``, ``[bound]``,
``[scheduler]``, ``[tune]``."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, Field, Strict, field_validator, model_validator

from ..errors import InputError

from ..registry import BIAS_MODELS, FORMULATIONS, LOOKUPS
from .types import Jobs, Length, NonNeg, Pos, Real, Seed, Whole, Section

__all__ = [
    "SampleConfig", "ElbowConfig", "ClusterConfig", "BoundConfig", "Weight", "SchedulerConfig", "Gain",
    "GainBounds", "TuneConfig"
]


class SampleConfig(Section):
    """The training grid of the ``sample`` stage (paper section 4.1, refined).

    The joint points span the envelope's joint ranges: a regular grid for one or two arm
    joints, a seeded space-filling design for three or more.  Payloads are the empty
    gripper once, then every non-zero mass with every dimension set.

    Attributes
    ----------
    joint_grid : int
        Points per joint angle on the regular grid over the envelope's joint range
        (airframes with at most two arm joints).
    joint_points : int
        Joint configurations of the space-filling design (scrambled Sobol points, seeded
        by ``seed``) for airframes with three or more arm joints, where a grid would have
        ``joint_grid^m`` points; a power of two keeps the design balanced.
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
        Seed of the velocity draw (``vectors`` only) and of the space-filling design.
    """

    joint_grid: Annotated[Whole, Field(ge=2, le=1000)] = 21
    joint_points: Annotated[Whole, Field(ge=2, le=10**6)] = 512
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


class ElbowConfig(Section):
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


class ClusterConfig(Section):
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


class BoundConfig(Section):
    """Local uncertainty bounds (``bound`` stage, paper eqs. 12-15, section 4.1).

    Attributes
    ----------
    formulation : str
        Which bound drives ``tune`` (every one is always stored): a key of
        :data:`aerogs_cli.core.registry.FORMULATIONS` (``normalized``, ``paper``).
    bias : str
        A key of :data:`aerogs_cli.core.registry.BIAS_MODELS`.
        ``gravity``: G is computed exactly online and ``N_hat`` covers the velocity terms;
        ``constant``: the whole of N is in the cluster's constant ``N_hat`` (paper).
    nominal : {"envelope", "centered", "mean"}
        ``mean``: ``M_hat`` is the member mean (paper); ``centered``: scaled so that the
        members' spread of ``eig(M_i^-1 M_hat)`` is centred on 1; ``envelope`` (default):
        the same over the members and ``centering_states`` fresh envelope states that the
        scheduler's lookup puts on the cluster (the states between grid points lie mostly
        above the members' spread: on the paper design the calibrated ``gamma_m`` drops
        from 0.874 to 0.65 at most, docs/certificate.md).
    centering_states : int
        Fresh envelope states of ``nominal = "envelope"`` (their own seed stream, disjoint
        from the calibration states; drawn in batches of ``calibration_batch``).
    percentile : float
        Percentile over training members of the raw (training) bounds, %.
    gamma_m_target : float
        Multiplicative bound that the certifiable K must reach in every cluster.
    alpha, delta : float
        Calibration: with confidence ``1 - delta`` (over the calibration draw), at least
        ``1 - alpha`` of the envelope states the scheduler assigns to a cluster lie inside
        both of its calibrated bounds (split-conformal, per cluster, one rank per block at
        ``alpha / 2`` and ``delta / 2``).  0.002: at 0.01 the paper design's Monte Carlo
        flights were inside only 99.81 % of the time, with excursions up to 0.43 s
        (docs/certificate.md, issue 18).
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
    nominal: Literal["envelope", "centered", "mean"] = "envelope"
    centering_states: Annotated[Whole, Field(ge=1, le=50_000_000)] = 1_000_000
    percentile: Annotated[Real, Field(gt=0, le=100)] = 99.0
    gamma_m_target: Annotated[Pos, Field(le=1e3)] = 0.8
    alpha: Annotated[Real, Field(gt=0, lt=0.5)] = 0.002
    delta: Annotated[Real, Field(gt=0, lt=0.5)] = 0.05
    calibration_seed: Seed = 3
    calibration_batch: Annotated[Whole, Field(ge=100, le=5_000_000)] = 200_000
    calibration_max: Annotated[Whole, Field(ge=100, le=50_000_000)] = 4_000_000
    n_jobs: Jobs = 2

    @field_validator("formulation", "bias")
    @classmethod
    def _registered(cls, v, info):
        table = FORMULATIONS if info.field_name == "formulation" else BIAS_MODELS
        if v not in table:
            raise ValueError(f"must be one of {', '.join(repr(k) for k in table)}, got {v!r}")
        return v


Weight = Annotated[NonNeg, Field(le=1e6)]
#: A registered scheduler lookup's name (:data:`aerogs_cli.core.registry.LOOKUPS`, filled by
#: :mod:`aerogs_cli.design.lookups`)
LookupName = Annotated[str, AfterValidator(LOOKUPS.check)]


class SchedulerConfig(Section):
    """Online cluster lookup and blending (paper section 4.2, eqs. 19-21).

    Attributes
    ----------
    k_neighbors : int
        Clusters blended at each step.
    lookup : str
        A registered lookup (:data:`aerogs_cli.core.registry.LOOKUPS`, one module each in
        :mod:`aerogs_cli.design.lookups`).  ``centroids``: the nearest schedule centroids (paper).  ``samples``: the nearest
        training samples vote for their clusters (the first ``k_neighbors`` distinct
        clusters among the nearest samples; each at the distance of its nearest sample).
        ``dynamics``: the same vote in a key of what moves the dynamics: the joint angles,
        and the square roots of the payload mass and central inertias (velocities are
        left out: the bounds cover the velocity box).
    weights : tuple of 2 n floats
        Per-variable weights of the normalised schedule vector
        ``[eps1, eps2, z_dot, phi_dot, theta_dot, psi_dot, eps1_dot, eps2_dot, m_p, a, b, c]``
        (any airframe: ``[joints, q_dot, m_p, a, b, c]``, 2 n values); equal weights (the
        default) stand for equal weights at any n.
    eps : float
        Added to each distance before inverting it (eq. 19).
    n_candidates : int
        Nearest samples the ``samples`` lookup asks for first (it asks for more when they
        hold fewer than ``k_neighbors`` distinct clusters, so the result does not depend
        on it; 24 makes a second query rare on the paper grid).
    """

    k_neighbors: Annotated[Whole, Field(ge=1, le=1000)] = 4
    lookup: LookupName = "dynamics"
    weights: tuple[Weight, ...] = (1.0,) * 12
    eps: Annotated[Pos, Field(le=1e3)] = 1e-6
    n_candidates: Annotated[Whole, Field(ge=1, le=10**5)] = 24

    @field_validator("weights")
    @classmethod
    def _width(cls, v):
        if len(v) < 8 or len(v) % 2:
            raise ValueError(f"{len(v)} values; a schedule vector has 2 n (12 for the paper's n = 6)")
        return v

    @model_validator(mode="after")
    def _check(self):
        if not any(w > 0 for w in self.weights):
            raise ValueError("at least one schedule weight must be positive")
        return self


Gain = Annotated[Pos, Field(le=1e9)]


class GainBounds(Section):
    """One coordinate's gain ranges (``[tune.gains]``); a key left out takes the section's
    ``kp_bounds`` or ``kd_bounds``."""

    kp: tuple[Gain, Gain] | None = None
    kd: tuple[Gain, Gain] | None = None

    @model_validator(mode="after")
    def _check(self):
        for name in ("kp", "kd"):
            b = getattr(self, name)
            if b is not None and not b[0] < b[1]:
                raise ValueError(f"{name}: low must be below high")
        return self


class TuneConfig(Section):
    """Per-cluster robust PD tuning (``tune`` stage, paper section 3.2).

    Attributes
    ----------
    method : {"ga", "nsga2"}
        ``ga``: the paper's scalar fitness J with a batched genetic algorithm.
        ``nsga2``: NSGA-II (pymoo) over (rmse, effort) with mu as a constraint; the final
        point is the Pareto point of smallest J.
    kp_bounds, kd_bounds : (float, float)
        Gain ranges of every coordinate, searched in log space (1/s^2, 1/s).
    gains : table of coordinate name to :class:`GainBounds`
        Per-coordinate gain ranges (``z``, ``phi``, ``theta``, ``psi`` and the arm joints
        by name, as ``aerogs airframe`` lists them; ``eps1``, ``eps2`` for the paper), e.g.
        ``[tune.gains] psi = { kp = [1.0, 500.0] }``; a coordinate not listed takes
        ``kp_bounds`` and ``kd_bounds``.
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
    gains: dict[Annotated[str, Strict(), Field(min_length=1, max_length=200)], GainBounds] = {}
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

    def axis_bounds(self, coordinates: tuple[str, ...]) -> tuple[tuple, tuple]:
        """``(kp, kd)``: one ``(low, high)`` pair per coordinate of ``coordinates``.

        Raises
        ------
        InputError
            ``gains`` names a coordinate the airframe does not have.
        """
        unknown = [c for c in self.gains if c not in coordinates]
        if unknown:
            raise InputError(f"tune.gains.{unknown[0]}: not a coordinate of the airframe (its coordinates: {', '.join(coordinates)})")
        rows = [self.gains.get(c, GainBounds()) for c in coordinates]
        kp = tuple(self.kp_bounds if r.kp is None else r.kp for r in rows)
        kd = tuple(self.kd_bounds if r.kd is None else r.kd for r in rows)
        return kp, kd
