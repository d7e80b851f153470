"""``[airframe]``: which vehicle the design is for (the paper's, or a URDF and its rotors)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, Strict, model_validator

from .types import Coord, NonNeg, Pos, Section

__all__ = ["AirframeConfig", "RotorConfig"]

Name = Annotated[str, Strict(), Field(min_length=1, max_length=200)]
Vec3 = tuple[Coord, Coord, Coord]


class RotorConfig(Section):
    """One rotor of a URDF airframe (see :mod:`aerogs_cli.airframe.rotors`).

    Attributes
    ----------
    name : str
    position : 3 floats, optional
        Rotor centre in the base frame, m (or give ``frame``).
    frame : str, optional
        A URDF link or frame rigidly attached to the base: the rotor sits at its origin
        and, unless ``axis`` is given, thrusts along its z axis.
    axis : 3 floats, optional
        Thrust axis in the base frame (default ``[0, 0, 1]``, or the frame's z axis).
    spin : "ccw" or "cw"
        Propeller rotation seen from above its thrust axis; the reaction torque on the
        body is ``-k T`` about the axis for ccw, ``+k T`` for cw.
    k : float
        Torque-to-thrust ratio, m.
    thrust_min, thrust_max : float
        Thrust limits, N.
    """

    name: Name
    position: Vec3 | None = None
    frame: Name | None = None
    axis: Vec3 | None = None
    spin: Literal["ccw", "cw"]
    k: Annotated[NonNeg, Field(le=10.0)]
    thrust_min: Annotated[NonNeg, Field(le=1e6)] = 0.0
    thrust_max: Annotated[Pos, Field(le=1e6)]

    @model_validator(mode="after")
    def _check(self):
        if (self.position is None) == (self.frame is None):
            raise ValueError(f"rotor {self.name!r}: give exactly one of position and frame")
        if not self.thrust_min < self.thrust_max:
            raise ValueError(f"rotor {self.name!r}: thrust_min must be below thrust_max")
        return self


class AirframeConfig(Section):
    """Which vehicle the design is for (:mod:`aerogs_cli.airframe`).

    ``kind = "paper"`` (default): the paper vehicle of ``[model]``; no other key.
    ``kind = "urdf"``: a URDF file and the rotors (gravity comes from ``[model] g``).

    Attributes
    ----------
    kind : "paper" or "urdf"
    urdf : str
        The URDF file, relative to the config file.
    base_link : str, optional
        Must be the URDF's root link (checked; default: that link).
    joints : list of str, optional
        Arm joints to control, in the URDF's tree order (default: every revolute,
        prismatic or continuous joint that is not a rotor's).
    locked : list of str
        Further joints held at zero (rotor joints of rotors given by ``frame`` are
        locked without being listed).
    grasp_frame : str
        URDF link or frame holding the payload.
    grasp_offset : 3 floats
        Payload centre in the grasp frame, m; the cuboid's edges a, b, c lie along the
        grasp frame's x, y, z.
    joint_limits : table of name to [low, high]
        Overrides of the URDF's limits, rad (m for prismatic joints).
    joint_torque_max : float, optional
        Symmetric torque limit of every arm joint, N m (default: each URDF effort).
    rotors : array of tables
        :class:`RotorConfig`, at least one.
    """

    kind: Literal["paper", "urdf"] = "paper"
    urdf: Name | None = None
    base_link: Name | None = None
    joints: tuple[Name, ...] | None = None
    locked: tuple[Name, ...] = ()
    grasp_frame: Name | None = None
    grasp_offset: Vec3 = (0.0, 0.0, 0.0)
    joint_limits: dict[Name, tuple[Coord, Coord]] = {}
    joint_torque_max: Annotated[Pos, Field(le=1e6)] | None = None
    rotors: tuple[RotorConfig, ...] = ()

    @model_validator(mode="after")
    def _check(self):
        if self.kind == "paper":
            extra = [k for k, f in type(self).model_fields.items() if k != "kind" and getattr(self, k) != f.default]
            if extra:
                raise ValueError(f"airframe.{extra[0]}: only for kind = \"urdf\" (the paper airframe is [model])")
            return self
        if self.urdf is None:
            raise ValueError("airframe.urdf: required for kind = \"urdf\" (the URDF file, relative to the config)")
        if self.grasp_frame is None:
            raise ValueError("airframe.grasp_frame: required for kind = \"urdf\" (the link or frame holding the payload)")
        if not self.rotors:
            raise ValueError("airframe.rotors: a URDF airframe needs its rotors ([[airframe.rotors]] tables)")
        names = [r.name for r in self.rotors]
        if len(set(names)) != len(names):
            raise ValueError("airframe.rotors: rotor names must be unique")
        for j, (lo, hi) in self.joint_limits.items():
            if not lo < hi:
                raise ValueError(f"airframe.joint_limits.{j}: low must be below high")
        return self
