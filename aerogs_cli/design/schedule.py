"""The schedule vector and the envelope over it, for an airframe with ``n = 4 + m`` coordinates.

The schedule vector of a state is

    s = [j_1 .. j_m, z_dot, phi_dot, theta_dot, psi_dot, j_1_dot .. j_m_dot, m_p, a, b, c]

of length ``2 n`` (the arm joints, every velocity, the payload): 12 for the paper's two
joints ``eps1, eps2``.  Its names and units come from the airframe's coordinates
(:class:`ScheduleLayout`); every lookup, sampler and envelope check uses this one
definition.

The envelope (``[envelope]``) is a box over the schedule vector.  Bound to an airframe
(:func:`bind_envelope`) it has one range and one rate bound per arm joint: the section's
``joint_low``, ``joint_high`` and ``joint_rate`` for every joint, or the joint's entry in
``[envelope.joints]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.config import EnvelopeConfig
from ..core.errors import InputError

__all__ = [
    "BODY", "PAYLOAD", "PAPER_JOINTS", "ScheduleLayout", "Envelope", "bind_envelope", "as_envelope",
    "schedule_vector", "layout_of",
]  # fmt: skip

#: The base coordinates (every airframe) and the payload's schedule variables.
BODY = ("z", "phi", "theta", "psi")
BODY_UNITS = ("m", "rad", "rad", "rad")
PAYLOAD = ("m_p", "a", "b", "c")
PAYLOAD_UNITS = ("kg", "m", "m", "m")
#: The paper airframe's arm joints.
PAPER_JOINTS = ("eps1", "eps2")


def schedule_vector(q: np.ndarray, qd: np.ndarray, payload: np.ndarray) -> np.ndarray:
    """``[joints (m), q_dot (n), m_p, a, b, c]``: (n,), (n,), (4,) -> (2 n,), or batched (..., 2 n)."""
    return np.concatenate([q[..., 4:], qd, payload], axis=-1)


def _rate_unit(unit: str) -> str:
    return unit + "/s"


@dataclass(frozen=True)
class ScheduleLayout:
    """Where each variable sits in the schedule vector of an airframe with ``m`` arm joints.

    Attributes
    ----------
    joints : tuple of str, length m
        Arm joint names (the airframe's coordinate names after ``z, phi, theta, psi``).
    joint_units : tuple of str, length m
        ``rad`` (revolute) or ``m`` (prismatic).
    """

    joints: tuple[str, ...]
    joint_units: tuple[str, ...] = ()

    def __post_init__(self):
        if not self.joint_units:
            object.__setattr__(self, "joint_units", ("rad",) * len(self.joints))
        if len(self.joint_units) != len(self.joints):
            raise InputError("a schedule layout needs one unit per joint")

    @classmethod
    def of_airframe(cls, af) -> "ScheduleLayout":
        """The layout of an :class:`~aerogs_cli.airframe.Airframe` (its coordinates after the base's)."""
        return cls(tuple(af.names[4:]), tuple(af.units[4:]))

    @property
    def m(self) -> int:
        return len(self.joints)

    @property
    def n(self) -> int:
        return 4 + self.m

    @property
    def width(self) -> int:
        return 2 * self.n

    @property
    def joint_slots(self) -> slice:
        return slice(0, self.m)

    @property
    def velocity_slots(self) -> slice:
        return slice(self.m, self.m + self.n)

    @property
    def payload_slots(self) -> slice:
        return slice(self.m + self.n, self.width)

    @property
    def coordinates(self) -> tuple[str, ...]:
        """The ``n`` coordinate names ``z, phi, theta, psi, joints``."""
        return BODY + self.joints

    @property
    def coordinate_units(self) -> tuple[str, ...]:
        return BODY_UNITS + self.joint_units

    @property
    def names(self) -> tuple[str, ...]:
        """The ``2 n`` schedule variable names (``eps1, eps2, z_dot, ..., eps2_dot, m_p, a, b, c`` for the paper)."""
        return self.joints + tuple(c + "_dot" for c in self.coordinates) + PAYLOAD

    @property
    def units(self) -> tuple[str, ...]:
        return self.joint_units + tuple(_rate_unit(u) for u in self.coordinate_units) + PAYLOAD_UNITS


def layout_of(width_or_n: int, *, n: bool = False) -> ScheduleLayout:
    """A layout from the schedule width (``2 n``) or from ``n``: the paper's joint names for
    ``m = 2``, ``j1 .. jm`` otherwise (for arrays whose airframe is not at hand)."""
    nn = int(width_or_n) if n else int(width_or_n) // 2
    if (not n and int(width_or_n) % 2) or nn < 4:
        raise InputError(f"no schedule layout has {'n' if n else 'width'} = {width_or_n}")
    m = nn - 4
    return ScheduleLayout(PAPER_JOINTS if m == 2 else tuple(f"j{i + 1}" for i in range(m)))


@dataclass(frozen=True)
class Envelope:
    """The envelope bound to an airframe's joints: what every stage reads of ``[envelope]``.

    Attributes
    ----------
    layout : ScheduleLayout
    config : EnvelopeConfig
    joint_low, joint_high, joint_rate : ndarray, shape (m,)
        Per-joint range (rad or m) and rate bound (rad/s or m/s).
    """

    layout: ScheduleLayout
    config: EnvelopeConfig
    joint_low: np.ndarray
    joint_high: np.ndarray
    joint_rate: np.ndarray

    @property
    def m(self) -> int:
        return self.layout.m

    @property
    def n(self) -> int:
        return self.layout.n

    @property
    def rates(self) -> np.ndarray:
        """Half-widths of the velocity box ``[z_dot, phi_dot, theta_dot, psi_dot, joint rates]``, (n,)."""
        e = self.config
        return np.r_[e.z_rate, e.body_rate, e.body_rate, e.body_rate, self.joint_rate]

    def ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """The envelope as ranges of the ``2 n`` schedule variables; payload dimensions run
        from 0 (the empty gripper) to ``dims_high``."""
        e, r = self.config, self.rates
        low = np.r_[self.joint_low, -r, 0.0, 0.0, 0.0, 0.0]
        high = np.r_[self.joint_high, r, e.mass_max, np.asarray(e.dims_high, float)]
        return low, high

    def __getattr__(self, name):
        # the scalar keys of [envelope] (attitude, mass_max, dims_low, ...) read through
        if name.startswith("_") or name in ("config", "layout"):
            raise AttributeError(name)
        return getattr(self.config, name)


def bind_envelope(envelope: EnvelopeConfig, af=None) -> Envelope:
    """``[envelope]`` bound to the arm joints of ``af`` (an Airframe or a ScheduleLayout; the
    paper's by default).

    Raises
    ------
    InputError
        A ``[envelope.joints]`` entry names no arm joint of the airframe, or a joint's range
        leaves the airframe's joint limits.
    """
    if isinstance(envelope, Envelope):
        envelope = envelope.config
    layout = ScheduleLayout(PAPER_JOINTS) if af is None else af if isinstance(af, ScheduleLayout) else ScheduleLayout.of_airframe(af)
    unknown = [j for j in envelope.joints if j not in layout.joints]
    if unknown:
        raise InputError(f"envelope.joints.{unknown[0]}: not an arm joint of the airframe (its arm joints: {', '.join(layout.joints)})")
    rows = np.array([envelope.joint_range(j) for j in layout.joints], float).reshape(layout.m, 3)
    env = Envelope(layout, envelope, rows[:, 0].copy(), rows[:, 1].copy(), rows[:, 2].copy())
    if af is not None and not isinstance(af, ScheduleLayout):
        _check_limits(env, af)
    return env


def _check_limits(env: Envelope, af) -> None:
    lo, hi = np.asarray(af.joint_low, float), np.asarray(af.joint_high, float)
    if env.m == 0:
        return
    if not env.config.joints:
        # one range for every joint (the paper's form): one message for the range
        if env.config.joint_low < lo.max() or env.config.joint_high > hi.min():
            raise InputError(f"envelope joint range [{env.config.joint_low:g}, {env.config.joint_high:g}] rad leaves the airframe's joint "
                             f"limits [{lo.max():g}, {hi.min():g}] rad")  # fmt: skip
        return
    for i, j in enumerate(env.layout.joints):
        if env.joint_low[i] < lo[i] or env.joint_high[i] > hi[i]:
            raise InputError(f"envelope range of joint {j} [{env.joint_low[i]:g}, {env.joint_high[i]:g}] leaves its limits "
                             f"[{lo[i]:g}, {hi[i]:g}]")  # fmt: skip


def as_envelope(envelope) -> Envelope:
    """An :class:`Envelope`, from itself or from an ``[envelope]`` of the paper airframe.

    An ``[envelope]`` with per-joint entries needs its airframe: use :func:`bind_envelope`.
    """
    if isinstance(envelope, Envelope):
        return envelope
    if isinstance(envelope, EnvelopeConfig):
        if envelope.joints:
            raise InputError("an [envelope] with per-joint ranges needs its airframe (bind_envelope(envelope, airframe))")
        return bind_envelope(envelope)
    raise InputError(f"expected an envelope, got {type(envelope).__name__}")
