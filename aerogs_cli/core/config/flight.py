"""What is flown: ``[scenario]`` (references, payload events), ``[simulate]``, ``[validate]``."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, Field, model_validator

from ..registry import CONTROLLERS

#: Joint sine amplitude of the default (paper) scenario, rad.
PAPER_SCENARIO_AMPLITUDE = 1.35
from .types import Coord, Flag, Jobs, NonNeg, Pos, Real, Seconds, Seed, Whole, Section

__all__ = [
    "Duration", "HoldRef", "SineRef", "WaypointsRef", "Reference", "PayloadEvent", "ScenarioConfig", "Force",
    "ControllerName", "SimulateConfig", "ValidateConfig"
]


#: A closed-loop run: longer than a day is not a scenario (resource limits are checked too).
Duration = Annotated[Pos, Field(le=86400.0)]


class HoldRef(Section):
    """Constant reference."""

    type: Literal["hold"] = "hold"
    value: Coord = 0.0


class SineRef(Section):
    """``offset + amplitude * sin(frequency * t + phase)`` (frequency in rad/s)."""

    type: Literal["sine"] = "sine"
    amplitude: Coord = 0.0
    frequency: Annotated[NonNeg, Field(le=1e4)] = 1.0
    phase: Coord = 0.0
    offset: Coord = 0.0


class WaypointsRef(Section):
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


class PayloadEvent(Section):
    """From time ``t`` (s) on, the gripper holds ``mass`` (kg) of size ``dims`` (m)."""

    t: Seconds = 0.0
    mass: Annotated[NonNeg, Field(le=1e3)] = 0.0
    dims: tuple[Annotated[NonNeg, Field(le=100.0)], Annotated[NonNeg, Field(le=100.0)], Annotated[NonNeg, Field(le=100.0)]] = (0.0, 0.0, 0.0)


class ScenarioConfig(Section):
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
    # 1.35 rad, not the paper's pi/2: the flown states must stay inside the design envelope
    # (+-pi/2 rad, +-pi/2 rad/s); at pi/2 the flown joint rates exceed it for 3.6 s (issue 18)
    eps1: Reference = SineRef(amplitude=PAPER_SCENARIO_AMPLITUDE, frequency=1.0)
    eps2: Reference = SineRef(amplitude=PAPER_SCENARIO_AMPLITUDE, frequency=1.0)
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


#: A registered controller's name (:data:`aerogs_cli.core.registry.CONTROLLERS`, filled by :mod:`aerogs_cli.laws`)
ControllerName = Annotated[str, AfterValidator(CONTROLLERS.check)]


class SimulateConfig(Section):
    """Closed-loop simulation on the true plant (``simulate`` stage, paper section 4.2).

    Attributes
    ----------
    controller : str
        A key of :data:`aerogs_cli.core.registry.CONTROLLERS` (``scheduled``,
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
    envelope_margin : float
        Tolerance of the envelope check on the *flown* states, a fraction of each schedule
        coordinate's range (default 0: the declared box itself; the reference is always
        checked against the declared box).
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
    envelope_margin: Annotated[NonNeg, Field(le=1.0)] = 0.0

    @model_validator(mode="after")
    def _check(self):
        ratio = self.plant_rate / self.control_rate
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError("plant_rate must be a whole multiple of control_rate")
        if self.disturbance_end < self.disturbance_start:
            raise ValueError("disturbance_end must not be before disturbance_start")
        return self


class ValidateConfig(Section):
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
