"""Scenarios: references with their derivatives, and the payload schedule.

A scenario gives, at any time, the desired ``q_des``, ``q_dot_des`` and ``q_ddot_des``
(one reference per coordinate: hold, sine or a cubic spline through waypoints, all
differentiated analytically) and the true payload ``[m_p, a, b, c]``.
"""

from __future__ import annotations

import numpy as np

from ..core.config import HoldRef, ScenarioConfig, SineRef, WaypointsRef
from ..core.errors import InputError
from ..design.schedule import BODY, PAPER_JOINTS

__all__ = ["COORDS", "reference", "references", "payload_at", "payload_switch_times"]

#: The paper airframe's coordinates.
COORDS = BODY + PAPER_JOINTS


def _one(ref, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if isinstance(ref, HoldRef):
        z = np.zeros_like(t)
        return z + ref.value, z, z
    if isinstance(ref, SineRef):
        w, A = ref.frequency, ref.amplitude
        arg = w * t + ref.phase
        return ref.offset + A * np.sin(arg), A * w * np.cos(arg), -A * w * w * np.sin(arg)
    if isinstance(ref, WaypointsRef):
        from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator  # here: slow to import

        if ref.shape == "monotone":
            slopes = PchipInterpolator(ref.times, ref.values).derivative()(ref.times)
            slopes[0] = slopes[-1] = 0.0  # still shape-preserving, and at rest at the ends
            spl = CubicHermiteSpline(ref.times, ref.values, slopes)
        else:
            spl = CubicSpline(ref.times, ref.values, bc_type="clamped")
        tc = np.clip(t, ref.times[0], ref.times[-1])
        inside = (t >= ref.times[0]) & (t <= ref.times[-1])
        return spl(tc), np.where(inside, spl(tc, 1), 0.0), np.where(inside, spl(tc, 2), 0.0)
    raise TypeError(f"unknown reference {ref!r}")


def references(scenario: ScenarioConfig, joints: tuple[str, ...] = PAPER_JOINTS) -> list:
    """The reference of each coordinate ``z, phi, theta, psi, joints``: an arm joint's
    ``[scenario.joints]`` entry, else ``eps1``/``eps2`` for the first two arm joints, else
    hold at 0.

    Raises
    ------
    InputError
        ``[scenario.joints]`` names a joint the airframe does not have.
    """
    unknown = [j for j in scenario.joints if j not in joints]
    if unknown:
        raise InputError(f"scenario.joints.{unknown[0]}: not an arm joint of the airframe (its arm joints: {', '.join(joints)})")
    out = [getattr(scenario, c) for c in BODY]
    for i, name in enumerate(joints):
        if name in scenario.joints:
            out.append(scenario.joints[name])
        elif i < len(PAPER_JOINTS):
            out.append(getattr(scenario, PAPER_JOINTS[i]))
        else:
            out.append(HoldRef())
    return out


def reference(scenario: ScenarioConfig, t, joints: tuple[str, ...] = PAPER_JOINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``q_des, qd_des, qdd_des`` at times ``t`` (k,), each of shape (k, n) for the arm
    joints ``joints`` (:func:`references`)."""
    t = np.atleast_1d(np.asarray(t, float))
    parts = [_one(r, t) for r in references(scenario, joints)]
    return tuple(np.stack([p[i] for p in parts], axis=1) for i in range(3))  # type: ignore[return-value]


def payload_switch_times(scenario: ScenarioConfig) -> np.ndarray:
    return np.asarray([e.t for e in scenario.payload], float)


def payload_at(scenario: ScenarioConfig, t, lag: float = 0.0, mass_scale: float = 1.0) -> np.ndarray:
    """Payload ``[m_p, a, b, c]`` in force at times ``t`` (n,) -> (n, 4).

    ``lag`` delays every switch (a declared payload that lags the true one);
    ``mass_scale`` scales the mass (a declared payload that differs).
    """
    t = np.atleast_1d(np.asarray(t, float))
    table = np.asarray([[e.mass * mass_scale, *e.dims] for e in scenario.payload], float)
    starts = payload_switch_times(scenario) + lag
    starts[0] = -np.inf
    idx = np.searchsorted(starts, t, side="right") - 1
    return table[idx]
