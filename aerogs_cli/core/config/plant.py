"""``[model]`` (the vehicle, arm and payload constants) and ``[envelope]`` (the flight envelope)."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, Strict, model_validator

from .types import Length, Mass, NonNeg, Pos, Real, Section

__all__ = ["ModelConfig", "HALF_PI", "JointRange", "EnvelopeConfig"]


class ModelConfig(Section):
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

Angle = Annotated[Real, Field(ge=-math.pi, le=math.pi)]
Rate = Annotated[NonNeg, Field(le=100.0)]


class JointRange(Section):
    """One arm joint's envelope (``[envelope.joints]``); a key left out takes the
    section's ``joint_low``, ``joint_high`` or ``joint_rate``.

    Attributes
    ----------
    low, high : float
        Joint range, rad (m for a prismatic joint).
    rate : float
        Bound on the joint's |rate|, rad/s (m/s).
    """

    low: Angle | None = None
    high: Angle | None = None
    rate: Rate | None = None


class EnvelopeConfig(Section):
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
        Range of every arm joint angle, rad (the paper's eps1 and eps2).
    joint_rate : float
        Bound on every arm joint's |rate| (``|eps1_dot|``, ``|eps2_dot|``), rad/s.
    joints : table of joint name to :class:`JointRange`
        Per-joint ranges and rate bounds of a URDF airframe's arm joints (names as in
        ``aerogs airframe``); a joint not listed takes ``joint_low``, ``joint_high`` and
        ``joint_rate``.  A name that is not an arm joint of the airframe is refused when
        the envelope is bound to it (:mod:`aerogs_cli.design.schedule`).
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

    joint_low: Angle = -HALF_PI
    joint_high: Angle = HALF_PI
    joint_rate: Rate = HALF_PI
    body_rate: Annotated[NonNeg, Field(le=100.0)] = 0.5
    z_rate: Annotated[NonNeg, Field(le=100.0)] = 0.5
    attitude: Annotated[Real, Field(ge=0, le=0.5)] = 0.1
    mass_max: Mass = 1.0
    empty_fraction: Annotated[Real, Field(ge=0, lt=1)] = 0.0625
    dims_low: tuple[Length, Length, Length] = (0.1, 0.02, 0.02)
    dims_high: tuple[Length, Length, Length] = (0.6, 0.08, 0.08)
    joints: dict[Annotated[str, Strict(), Field(min_length=1, max_length=200)], JointRange] = {}

    @model_validator(mode="after")
    def _check(self):
        if not self.joint_low < self.joint_high:
            raise ValueError("joint_low must be below joint_high")
        if any(h < lo for lo, h in zip(self.dims_low, self.dims_high)):
            raise ValueError("dims_high must not be below dims_low")
        for name in self.joints:
            lo, hi, _ = self.joint_range(name)
            if not lo < hi:
                raise ValueError(f"joints.{name}: low ({lo:g}) must be below high ({hi:g})")
        return self

    def joint_range(self, name: str) -> tuple[float, float, float]:
        """``(low, high, rate)`` of the arm joint ``name``: its ``joints`` entry, else the section's."""
        r = self.joints.get(name, JointRange())
        return (self.joint_low if r.low is None else r.low, self.joint_high if r.high is None else r.high,
                self.joint_rate if r.rate is None else r.rate)  # fmt: skip

    @property
    def rates(self) -> tuple[float, ...]:
        """Half-widths of the velocity box ``[z_dot, phi_dot, theta_dot, psi_dot, eps1_dot, eps2_dot]``."""
        return (self.z_rate, self.body_rate, self.body_rate, self.body_rate, self.joint_rate, self.joint_rate)
