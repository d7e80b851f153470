"""The envelope check on the declared box (issue 18 item 2, issue 17 section 4).

Before: the flown states were checked with an undocumented 2 % margin, only the upper side
of a coordinate was reported ("reaches 1.662" where the extreme is -1.685), the README's
``amplitude = 1.5708`` warned ``eps1 above 1.571 rad (reaches 1.571)``, and a zero-rate
envelope scored ``0 / 0`` as outside.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aerogs_cli.core.config import EnvelopeConfig, SimulateConfig
from aerogs_cli.validation.coverage import bound_ratio
from aerogs_cli.validation.envelope import NAMES, describe, design_envelope, time_outside
from aerogs_cli.core.errors import InputError

DT = 0.01


def _inside(env, n):
    """n schedule rows at the box centre, holding a payload inside the box."""
    s = np.tile(0.5 * (env.low + env.high), (n, 1))
    s[:, 8] = 0.5 * env.high[8]
    s[:, 9:12] = 0.5 * (env.low[9:12] + env.high[9:12])
    return s


def test_both_sides_are_reported_with_their_own_time_and_extreme():
    env = design_envelope(EnvelopeConfig())
    s = _inside(env, 200)
    j = NAMES.index("eps2")
    s[:50, j] = np.linspace(1.6, 1.662, 50)  # 0.5 s above
    s[100:180, j] = -np.linspace(1.6, 1.685, 80)  # 0.8 s below
    text = describe(env, s, DT)
    assert "eps2 above 1.571 rad for 0.5 s (reaches 1.662)" in text
    assert "eps2 below -1.571 rad for 0.8 s (reaches -1.685)" in text
    assert time_outside(env, s, DT)[j] == pytest.approx(1.3)


def test_a_rounded_declaration_is_compared_with_the_declared_bound_and_printed_apart():
    # the README's mission example: amplitude 1.5708 against joint_high = pi/2
    env = design_envelope(EnvelopeConfig())
    s = _inside(env, 10)
    s[3, 0] = 1.5708
    text = describe(env, s, DT)
    assert text == "eps1 above 1.570796 rad for 0.01 s (reaches 1.5708)", text
    bound, reach = text.split(" above ")[1].split(" rad")[0], text.split("reaches ")[1].rstrip(")")
    assert bound != reach and float(bound) == pytest.approx(math.pi / 2, abs=1e-6)
    # exactly the declared value is inside, on both sides
    s[3, 0] = math.pi / 2
    s[4, 0] = -math.pi / 2
    assert time_outside(env, s, DT).sum() == 0 and describe(env, s, DT) == ""


def test_zero_width_ranges_count_the_bound_itself_as_inside():
    env = design_envelope(EnvelopeConfig(joint_rate=0.0, body_rate=0.0, z_rate=0.0))
    s = _inside(env, 10)
    assert np.all(s[:, 2:8] == 0)
    assert time_outside(env, s, DT).sum() == 0
    s[2, NAMES.index("eps1_dot")] = 1e-12
    assert time_outside(env, s, DT)[NAMES.index("eps1_dot")] == pytest.approx(DT)
    assert "eps1_dot above 0 rad/s" in describe(env, s, DT)
    # 0 / 0 scores as a state on its bound (inside), x / 0 as outside
    r = bound_ratio(np.array([0.0, 1e-9, 0.5]), np.array([0.0, 0.0, 1.0]))
    assert r[0] == 0.0 and np.isinf(r[1]) and r[2] == 0.5


def test_the_margin_is_explicit_defaults_to_zero_and_is_said():
    assert SimulateConfig().envelope_margin == 0.0
    env = design_envelope(EnvelopeConfig())
    s = _inside(env, 10)
    j = NAMES.index("eps1")
    s[0, j] = env.high[j] * 1.01  # 0.5 % of the range beyond
    assert time_outside(env, s, DT)[j] == pytest.approx(DT)
    assert time_outside(env, s, DT, margin=0.02)[j] == 0
    s[1, j] = env.high[j] + 0.03 * (env.high[j] - env.low[j])
    assert "beyond a margin of 0.02 of each range" in describe(env, s, DT, 0.02)
    with pytest.raises(InputError):
        time_outside(env, s, DT, margin=-0.1)


def test_the_payload_size_counts_only_when_holding_something():
    env = design_envelope(EnvelopeConfig())
    s = _inside(env, 4)
    s[0, 8:12] = 0.0  # empty gripper: dims 0, below dims_low, yet inside
    assert time_outside(env, s, DT).sum() == 0
    s[1, 9] = 0.05  # holding a payload shorter than dims_low
    assert "a below 0.1 m for 0.01 s (reaches 0.05)" in describe(env, s, DT)
