"""The configuration-space grid (``sample`` stage): sizes, payloads, velocities, layout.

Grid sizes are counted from the config independently (joint points x payloads x
velocity vectors); the paper-size grid is sampled once, every other test uses a small
custom ``SampleConfig``.
"""

from __future__ import annotations

import numpy as np
import pytest

from aerogs_cli.config import ModelConfig, SampleConfig, load_config
from aerogs_cli.model import bias_forces, gravity, input_matrix, mass_matrix
from aerogs_cli.sampling import payload_grid, random_states, sample, velocity_vectors

from .conftest import PAPER

SMALL = SampleConfig(
    joint_grid=4,
    masses=(0.0, 0.3, 0.9),
    dimensions=((0.1, 0.02, 0.03), (0.5, 0.07, 0.06)),
    n_velocities=3,
    seed=5,
)


@pytest.fixture(scope="module")
def paper_cfg():
    return load_config(PAPER)


@pytest.fixture(scope="module")
def paper_samples(paper_cfg):
    return sample(paper_cfg.model, paper_cfg.sample)


@pytest.fixture(scope="module")
def small_samples():
    return sample(ModelConfig(), SMALL)


# --------------------------------------------------------------------------------------
# the paper grid
# --------------------------------------------------------------------------------------


def test_paper_grid_has_28880_valid_samples(paper_cfg, paper_samples):
    s = paper_samples
    assert len(s.schedule) == 28_880
    assert s.n_invalid == 0
    for name in ("q", "qd", "payload", "N", "G"):
        assert len(getattr(s, name)) == 28_880
    assert s.M.shape == (28_880, 6, 6) and s.B.shape == (28_880, 6, 6)
    # every stored M is symmetric positive definite, every value finite
    assert np.isfinite(s.M).all() and np.isfinite(s.N).all()
    np.testing.assert_allclose(s.M, np.swapaxes(s.M, 1, 2), rtol=0, atol=1e-12)
    assert np.linalg.eigvalsh(s.M)[:, 0].min() > 0
    # and the grid really is 19 x 19 joint points x 16 payloads x 5 velocity vectors
    assert len(np.unique(s.q[:, 4])) == 19 and len(np.unique(s.q[:, 5])) == 19
    assert len(np.unique(s.payload, axis=0)) == 16
    assert len(np.unique(s.qd, axis=0)) == 5
    assert len(np.unique(s.schedule, axis=0)) == 28_880  # no duplicate state


def test_paper_payload_grid(paper_cfg):
    P = payload_grid(paper_cfg.sample)
    assert P.shape == (16, 4)
    empty = P[P[:, 0] == 0.0]
    assert empty.shape == (1, 4) and np.all(empty == 0.0)
    assert np.array_equal(P[0], np.zeros(4))  # the empty gripper comes first
    # every non-zero mass with every dimension set, exactly once
    expected = {(m, *d) for m in paper_cfg.sample.masses if m > 0 for d in paper_cfg.sample.dimensions}
    got = [tuple(r) for r in P[1:]]
    assert len(got) == len(set(got)) == 15
    assert set(got) == expected


def test_payload_grid_without_empty_gripper():
    cfg = SampleConfig(masses=(0.2, 0.4), dimensions=((0.1, 0.02, 0.02),))
    P = payload_grid(cfg)
    np.testing.assert_array_equal(P, [[0.2, 0.1, 0.02, 0.02], [0.4, 0.1, 0.02, 0.02]])


# --------------------------------------------------------------------------------------
# velocity vectors
# --------------------------------------------------------------------------------------


def test_velocity_vectors_zero_first_then_within_limits():
    cfg = SampleConfig(n_velocities=50, max_z_rate=0.3, max_attitude_rate=0.7, max_joint_rate=1.1, seed=3)
    V = velocity_vectors(cfg)
    assert V.shape == (50, 6)
    np.testing.assert_array_equal(V[0], np.zeros(6))
    limits = np.array([0.3, 0.7, 0.7, 0.7, 1.1, 1.1])
    assert np.all(np.abs(V[1:]) <= limits)
    # drawn over the whole range, not a corner of it: each component spans most of it
    assert np.all(V[1:].max(axis=0) > 0.6 * limits) and np.all(V[1:].min(axis=0) < -0.6 * limits)


def test_velocity_vectors_are_seeded():
    a = velocity_vectors(SampleConfig(n_velocities=6, seed=11))
    b = velocity_vectors(SampleConfig(n_velocities=6, seed=11))
    c = velocity_vectors(SampleConfig(n_velocities=6, seed=12))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[1:], c[1:])
    np.testing.assert_array_equal(c[0], np.zeros(6))


def test_single_velocity_vector_is_zero():
    V = velocity_vectors(SampleConfig(n_velocities=1))
    np.testing.assert_array_equal(V, np.zeros((1, 6)))


# --------------------------------------------------------------------------------------
# sample(): layout, determinism, dynamics
# --------------------------------------------------------------------------------------


def test_small_grid_size_and_order(small_samples):
    s = small_samples
    g, n_p, n_v = SMALL.joint_grid, len(payload_grid(SMALL)), SMALL.n_velocities
    assert n_p == 1 + 2 * 2
    assert len(s.schedule) + s.n_invalid == g * g * n_p * n_v
    assert s.n_invalid == 0
    angles = np.linspace(SMALL.joint_low, SMALL.joint_high, g)
    # payload-major, then velocity vector, then joint grid (eps1-major)
    i = 0
    for pay in payload_grid(SMALL):
        for vel in velocity_vectors(SMALL):
            for e1 in angles:
                for e2 in angles:
                    np.testing.assert_array_equal(s.payload[i], pay)
                    np.testing.assert_array_equal(s.qd[i], vel)
                    np.testing.assert_array_equal(s.q[i], [0, 0, 0, 0, e1, e2])
                    i += 1
    assert i == len(s.schedule)


def test_schedule_columns(small_samples):
    s = small_samples
    assert s.schedule.shape == (len(s.q), 12)
    np.testing.assert_array_equal(s.schedule[:, 0:2], s.q[:, 4:6])
    np.testing.assert_array_equal(s.schedule[:, 2:8], s.qd)
    np.testing.assert_array_equal(s.schedule[:, 8:12], s.payload)
    # hover attitude, z = 0
    np.testing.assert_array_equal(s.q[:, :4], 0.0)
    np.testing.assert_array_equal(s.schedule_low, s.schedule.min(axis=0))
    np.testing.assert_array_equal(s.schedule_high, s.schedule.max(axis=0))
    np.testing.assert_array_equal(s.velocities, velocity_vectors(SMALL))


def test_dynamics_match_the_model(small_samples):
    s = small_samples
    model = ModelConfig()
    np.testing.assert_allclose(s.M, mass_matrix(model, s.q, s.payload), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(s.N, bias_forces(model, s.q, s.qd, s.payload), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(s.G, gravity(model, s.q, s.payload), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(s.B, input_matrix(s.q), rtol=1e-13, atol=1e-15)
    # N = C qd + G: with qd = 0, N is G
    still = np.all(s.qd == 0, axis=1)
    assert still.any()
    np.testing.assert_allclose(s.N[still], s.G[still], rtol=1e-12, atol=1e-12)


def test_sample_is_deterministic(small_samples):
    again = sample(ModelConfig(), SMALL)
    for name in ("schedule", "q", "qd", "payload", "M", "N", "G", "B", "velocities"):
        np.testing.assert_array_equal(getattr(again, name), getattr(small_samples, name), err_msg=name)
    assert again.n_invalid == small_samples.n_invalid


def test_sample_seed_changes_velocities_only():
    other = SMALL.model_copy(update={"seed": SMALL.seed + 1})
    a, b = sample(ModelConfig(), SMALL), sample(ModelConfig(), other)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.payload, b.payload)
    np.testing.assert_array_equal(a.M, b.M)  # M does not depend on velocities
    assert not np.allclose(a.qd, b.qd)


def test_progress_called_once_per_payload():
    calls = []
    sample(ModelConfig(), SMALL, progress=lambda *a: calls.append(a))
    n_p = len(payload_grid(SMALL))
    assert calls == [("sample", i + 1, n_p) for i in range(n_p)]


# --------------------------------------------------------------------------------------
# random_states (held-out coverage)
# --------------------------------------------------------------------------------------


def test_random_states_inside_ranges_and_off_grid(small_samples):
    s = small_samples
    low, high = s.schedule_low, s.schedule_high
    n = 2000
    sched, q, qd, pay = random_states(SMALL, low, high, n, seed=7)
    assert sched.shape == (n, 12) and q.shape == (n, 6) and qd.shape == (n, 6) and pay.shape == (n, 4)
    # inside the sampled ranges
    assert np.all(sched >= low) and np.all(sched <= high)
    masses = np.asarray(SMALL.masses)
    dims = np.asarray(SMALL.dimensions)
    assert np.all(pay[:, 0] >= masses.min()) and np.all(pay[:, 0] <= masses.max())
    nonempty = pay[:, 0] > 0
    assert np.all(pay[nonempty, 1:] >= dims.min(axis=0)) and np.all(pay[nonempty, 1:] <= dims.max(axis=0))
    np.testing.assert_array_equal(pay[~nonempty, 1:], 0.0)
    # consistent layout
    np.testing.assert_array_equal(q[:, 4:6], sched[:, 0:2])
    np.testing.assert_array_equal(q[:, :4], 0.0)
    np.testing.assert_array_equal(qd, sched[:, 2:8])
    np.testing.assert_array_equal(pay, sched[:, 8:12])
    # not on the grid: no joint angle, velocity vector or payload of the grid
    angles = np.unique(s.q[:, 4])
    assert not np.isin(sched[:, 0], angles).any() and not np.isin(sched[:, 1], angles).any()
    grid_vel = {tuple(v) for v in s.velocities}
    assert not any(tuple(v) in grid_vel for v in qd)
    # non-empty payloads are off the grid's masses; the empty gripper appears with the
    # grid's share of empty payloads (binomial, 5 sigma)
    assert not np.isin(pay[nonempty, 0], masses).any()
    share = 1.0 / len(payload_grid(SMALL)) if 0.0 in SMALL.masses else 0.0
    assert abs((~nonempty).mean() - share) <= 5 * np.sqrt(share * (1 - share) / n) + 1e-12
    # spread over the ranges (uniform draws): every column covers most of its range
    # (the dimensions' range is the configured sets', the sampled one also holds the
    # empty gripper's zeros)
    span = np.r_[(high - low)[:9], dims.max(axis=0) - dims.min(axis=0)]
    spread = sched.max(axis=0) - sched.min(axis=0)
    assert np.all(span > 0)
    assert np.all(spread > 0.9 * span)


def test_random_states_are_seeded(small_samples):
    low, high = small_samples.schedule_low, small_samples.schedule_high
    a = random_states(SMALL, low, high, 50, seed=1)[0]
    b = random_states(SMALL, low, high, 50, seed=1)[0]
    c = random_states(SMALL, low, high, 50, seed=2)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
