"""The flight envelope a design covers, and how long a run spends outside it.

A design is only as good as the states it was sampled on: the bounds, the gains and
their certificate say nothing about a 3 kg payload when the heaviest sampled one is
1 kg, nor about a joint at 2.5 rad or turning at 6 rad/s.  :func:`design_envelope` gives
the covered box of the schedule vector
``[eps1, eps2, z_dot, phi_dot, theta_dot, psi_dot, eps1_dot, eps2_dot, m_p, a, b, c]``
(any airframe: ``[joints, q_dot, m_p, a, b, c]``; the only place that says where it comes
from: the design's declared ``[envelope]``);
:func:`time_outside` measures
each coordinate's time outside that box along a trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.config import EnvelopeConfig, ScenarioConfig, WaypointsRef
from ..core.errors import InputError
from ..design.sampling import SCHEDULE_NAMES, SCHEDULE_UNITS
from ..design.schedule import Envelope as BoundEnvelope, as_envelope

__all__ = ["NAMES", "UNITS", "Envelope", "design_envelope", "time_outside", "describe", "waypoint_overshoots"]

#: The paper airframe's schedule names and units (any airframe: the box's own ``names``).
NAMES = SCHEDULE_NAMES
UNITS = SCHEDULE_UNITS


@dataclass(frozen=True)
class Envelope:
    """A box of the schedule vector.

    Attributes
    ----------
    low, high : ndarray, shape (2 n,)
        Bounds per coordinate (SI units, :attr:`units`).
    source : str
        Where the box comes from (for the report).
    names, units : tuple of str, length 2 n
        The schedule variables (the paper's :data:`NAMES` by default).
    """

    low: np.ndarray
    high: np.ndarray
    source: str
    names: tuple = NAMES
    units: tuple = UNITS


def design_envelope(envelope: EnvelopeConfig | BoundEnvelope) -> Envelope:
    """The box a design covers: its declared flight envelope (joint ranges, rates, payloads).

    Parameters
    ----------
    envelope : EnvelopeConfig or the envelope bound to the airframe (:func:`aerogs_cli.design.schedule.bind_envelope`)
        The design's ``[envelope]`` (from its artifacts' recorded config).  The payload's
        dimensions are checked against ``[dims_low, dims_high]`` when it holds something.
    """
    env = as_envelope(envelope)
    low, high = env.ranges()
    low = low.copy()
    low[-3:] = env.dims_low
    return Envelope(low=low, high=high, source="the design's declared [envelope]", names=env.layout.names,
                    units=env.layout.units)  # fmt: skip


def _outside(env: Envelope, schedule: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Per step and coordinate: below the box, above the box (both ``(k, 2 n)`` bool).

    The comparison is against the declared bounds themselves (a state equal to a bound is
    inside, also on a zero-width range such as a zero rate limit), widened by ``margin``
    times each coordinate's range.  The payload's size only counts when it holds
    something (``m_p > 0``).
    """
    if not (0.0 <= margin <= 1.0):
        raise InputError(f"the envelope margin is a fraction of each range in [0, 1] (got {margin})")
    tol = margin * (env.high - env.low)
    below = schedule < env.low - tol
    above = schedule > env.high + tol
    w = schedule.shape[1]
    if w != len(env.low):
        raise InputError(f"schedule vectors of {w} variables against an envelope of {len(env.low)}")
    holding = (schedule[:, w - 4] > 0)[:, None]
    below[:, w - 3 :] &= holding
    above[:, w - 3 :] &= holding
    return below, above


def time_outside(env: Envelope, schedule: np.ndarray, dt: float, margin: float = 0.0) -> np.ndarray:
    """Seconds each coordinate spends outside the envelope (either side).

    Parameters
    ----------
    schedule : ndarray, shape (k, 2 n)
        One row per step of length ``dt`` (s).
    margin : float
        Tolerance as a fraction of each coordinate's range (default 0: the declared box;
        ``simulate.envelope_margin`` sets it for the flown states).

    Returns
    -------
    ndarray, shape (2 n,)
    """
    below, above = _outside(env, schedule, margin)
    return (below | above).sum(axis=0) * dt


def _pair(bound: float, value: float) -> tuple[str, str]:
    """The bound and the value with the fewest digits (>= 4) that tell them apart."""
    for digits in range(4, 18):
        a, b = f"{bound:.{digits}g}", f"{value:.{digits}g}"
        if a != b:
            return a, b
    return repr(float(bound)), repr(float(value))


def describe(env: Envelope, schedule: np.ndarray, dt: float, margin: float = 0.0) -> str:
    """``"eps2 above 1.571 rad for 0.8 s (reaches 1.662); eps2 below -1.571 rad ..."``.

    Every coordinate outside the box, each side on its own with its time and its extreme
    (the largest value above the high bound, the smallest below the low one), bounds and
    extremes printed with enough digits to tell them apart.  With a margin the text says so.
    """
    below, above = _outside(env, schedule, margin)
    parts = []
    for j in range(len(env.names)):
        for mask, word, bound, pick in ((above[:, j], "above", env.high[j], np.max),
                                        (below[:, j], "below", env.low[j], np.min)):  # fmt: skip
            if not mask.any():
                continue
            b, v = _pair(float(bound) + 0.0, float(pick(schedule[mask, j])) + 0.0)  # + 0.0: no "-0"
            parts.append(f"{env.names[j]} {word} {b} {env.units[j]} for {mask.sum() * dt:.3g} s (reaches {v})")
    text = "; ".join(parts)
    if text and margin > 0:
        text += f" (beyond a margin of {margin:g} of each range)"
    return text


def waypoint_overshoots(scenario: ScenarioConfig, joints: tuple[str, ...] | None = None) -> list[str]:
    """Warnings for cubic waypoint references that leave the range of their waypoints.

    A clamped cubic spline through ``z = 1, 1.5, 1.5`` reaches 1.588 m between the two
    equal waypoints; ``shape = "monotone"`` never leaves the waypoints' range.
    """
    from ..simulation.scenario import COORDS, _one, references

    coords = COORDS if joints is None else COORDS[:4] + tuple(joints)
    refs = references(scenario) if joints is None else references(scenario, tuple(joints))
    out = []
    for i, (name, ref) in enumerate(zip(coords, refs)):
        if joints is not None and i >= 4 and name not in scenario.joints and i - 4 < 2:
            name = ("eps1", "eps2")[i - 4]  # the key the reference came from
        if not isinstance(ref, WaypointsRef) or ref.shape != "cubic":
            continue
        v = np.asarray(ref.values, float)
        t = np.linspace(ref.times[0], ref.times[-1], 2001)
        x = _one(ref, t)[0]
        seg = np.clip(np.searchsorted(ref.times, t, side="right") - 1, 0, len(v) - 2)
        lo, hi = np.minimum(v[seg], v[seg + 1]), np.maximum(v[seg], v[seg + 1])
        tol = 1e-3 * max(float(np.ptp(v)), 1e-3)
        over = (x > hi + tol) | (x < lo - tol)
        if over.any():
            k = int(np.argmax(np.where(over, np.maximum(x - hi, lo - x), -np.inf)))
            unit = "m" if name == "z" else "rad"
            out.append(f"scenario.{name}: the cubic reference reaches {x[k]:.4g} {unit} at t = {t[k]:.3g} s, beyond "
                       f"its waypoints {v[seg[k]]:g} and {v[seg[k] + 1]:g} (shape = \"monotone\" stays between them)")  # fmt: skip
    return out
