"""The flight envelope a design covers, and how long a run spends outside it.

A design is only as good as the states it was sampled on: the bounds, the gains and
their certificate say nothing about a 3 kg payload when the heaviest sampled one is
1 kg, nor about a joint at 2.5 rad or turning at 6 rad/s.  :func:`design_envelope` gives
the covered box of the schedule vector
``[eps1, eps2, z_dot, phi_dot, theta_dot, psi_dot, eps1_dot, eps2_dot, m_p, a, b, c]``
(the only place that says where it comes from: the design's declared ``[envelope]``);
:func:`time_outside` measures
each coordinate's time outside that box along a trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.config import EnvelopeConfig, ScenarioConfig, WaypointsRef

__all__ = ["NAMES", "UNITS", "Envelope", "design_envelope", "schedule_of", "time_outside", "describe", "waypoint_overshoots"]

NAMES = ("eps1", "eps2", "z_dot", "phi_dot", "theta_dot", "psi_dot", "eps1_dot", "eps2_dot", "m_p", "a", "b", "c")
UNITS = ("rad", "rad", "m/s", "rad/s", "rad/s", "rad/s", "rad/s", "rad/s", "kg", "m", "m", "m")


@dataclass(frozen=True)
class Envelope:
    """A box of the schedule vector.

    Attributes
    ----------
    low, high : ndarray, shape (12,)
        Bounds per coordinate (SI units, :data:`UNITS`).
    source : str
        Where the box comes from (for the report).
    """

    low: np.ndarray
    high: np.ndarray
    source: str


def design_envelope(envelope: EnvelopeConfig) -> Envelope:
    """The box a design covers: its declared flight envelope (joint range, rates, payloads).

    Parameters
    ----------
    envelope : EnvelopeConfig
        The design's ``[envelope]`` (from its artifacts' recorded config).  The payload's
        dimensions are checked against ``[dims_low, dims_high]`` when it holds something.
    """
    from ..design.sampling import envelope_ranges

    low, high = envelope_ranges(envelope)
    low = low.copy()
    low[9:12] = envelope.dims_low
    return Envelope(low=low, high=high, source="the design's declared [envelope]")


def schedule_of(q: np.ndarray, qd: np.ndarray, payload: np.ndarray) -> np.ndarray:
    """Schedule vectors (n, 12) of states ``q``, ``qd`` (n, 6) and payloads (n, 4)."""
    return np.concatenate([q[:, 4:6], qd, payload], axis=1)


def time_outside(env: Envelope, schedule: np.ndarray, dt: float, margin: float = 0.0) -> np.ndarray:
    """Seconds each coordinate spends outside the envelope.

    Parameters
    ----------
    schedule : ndarray, shape (n, 12)
        One row per step of length ``dt`` (s).
    margin : float
        Tolerance as a fraction of each coordinate's range (a flown state overshoots its
        reference by its tracking error).  The payload's size only counts when it holds
        something (``m_p > 0``).

    Returns
    -------
    ndarray, shape (12,)
    """
    width = np.maximum(env.high - env.low, 1e-12)
    tol = 1e-9 + margin * width
    out = (schedule < env.low - tol) | (schedule > env.high + tol)
    out[:, 9:12] &= (schedule[:, 8] > 0)[:, None]
    return out.sum(axis=0) * dt


def describe(env: Envelope, schedule: np.ndarray, seconds: np.ndarray) -> str:
    """``"m_p above 1 kg (reaches 3) for 20.0 s; ..."`` for the coordinates outside."""
    parts = []
    for j in np.flatnonzero(seconds > 0):
        col = schedule[:, j]
        if col.max() > env.high[j]:
            parts.append(f"{NAMES[j]} above {env.high[j]:.4g} {UNITS[j]} (reaches {col.max():.4g}) for {seconds[j]:.3g} s")
        else:
            parts.append(f"{NAMES[j]} below {env.low[j]:.4g} {UNITS[j]} (reaches {col.min():.4g}) for {seconds[j]:.3g} s")
    return "; ".join(parts)


def waypoint_overshoots(scenario: ScenarioConfig) -> list[str]:
    """Warnings for cubic waypoint references that leave the range of their waypoints.

    A clamped cubic spline through ``z = 1, 1.5, 1.5`` reaches 1.588 m between the two
    equal waypoints; ``shape = "monotone"`` never leaves the waypoints' range.
    """
    from ..simulation.scenario import COORDS, _one

    out = []
    for name in COORDS:
        ref = getattr(scenario, name)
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
