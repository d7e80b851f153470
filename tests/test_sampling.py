"""The configuration-space grid (``sample`` stage): sizes, payloads, velocities, layout.

Grid sizes are counted from the config independently (joint points x payloads x
velocity vectors); the paper-size grid is sampled once, every other test uses a small
custom ``SampleConfig``.
"""

from __future__ import annotations

import numpy as np
import pytest

from aerogs_cli.core.config import EnvelopeConfig, ModelConfig, SampleConfig, load_config
from aerogs_cli.airframe import bias_forces, gravity, input_matrix, mass_matrix
from aerogs_cli.design.sampling import envelope_ranges, envelope_states, payload_grid, sample, velocity_vectors

from .conftest import PAPER

SMALL = SampleConfig(
    joint_grid=4,
    masses=(0.0, 0.3, 0.9),
    dimensions=((0.1, 0.02, 0.03), (0.5, 0.07, 0.06)),
    velocity="vectors",
    n_velocities=3,
    seed=5,
)
ENV = EnvelopeConfig()


@pytest.fixture(scope="module")
def paper_cfg():
    return load_config(PAPER)


@pytest.fixture(scope="module")
def paper_samples(paper_cfg):
    return sample(paper_cfg.model, paper_cfg.envelope, paper_cfg.sample)


@pytest.fixture(scope="module")
def small_samples():
    return sample(ModelConfig(), ENV, SMALL)


# --------------------------------------------------------------------------------------
# the paper grid
# --------------------------------------------------------------------------------------


def test_paper_grid_has_79821_valid_configurations(paper_cfg, paper_samples):
    s = paper_samples
    n = 21 * 21 * (1 + 15 * 12)  # joint grid x (empty gripper + masses x dimension sets)
    assert n == 79_821
    assert len(s.schedule) == n
    assert s.n_invalid == 0
    for name in ("q", "qd", "payload", "N", "G", "N_center"):
        assert len(getattr(s, name)) == n
    assert s.M.shape == (n, 6, 6) and s.B.shape == (n, 6, 6)
    # box sampling: every sample at rest, so N is G; N_center adds the velocity box's centre
    np.testing.assert_array_equal(s.qd, 0.0)
    np.testing.assert_allclose(s.N, s.G, rtol=1e-12, atol=1e-12)
    # every stored M is symmetric positive definite, every value finite
    assert np.isfinite(s.M).all() and np.isfinite(s.N).all()
    np.testing.assert_allclose(s.M, np.swapaxes(s.M, 1, 2), rtol=0, atol=1e-12)
    assert np.linalg.eigvalsh(s.M)[:, 0].min() > 0
    # and the grid really is 21 x 21 joint points
    assert len(np.unique(s.q[:, 4])) == 21 and len(np.unique(s.q[:, 5])) == 21
    assert len(np.unique(s.payload, axis=0)) == 181
    assert len(np.unique(s.schedule, axis=0)) == n  # no duplicate state


def test_paper_payload_grid(paper_cfg):
    P = payload_grid(paper_cfg.sample)
    assert P.shape == (181, 4)
    empty = P[P[:, 0] == 0.0]
    assert empty.shape == (1, 4) and np.all(empty == 0.0)
    assert np.array_equal(P[0], np.zeros(4))  # the empty gripper comes first
    # every non-zero mass with every dimension set, exactly once
    expected = {(m, *d) for m in paper_cfg.sample.masses if m > 0 for d in paper_cfg.sample.dimensions}
    got = [tuple(r) for r in P[1:]]
    assert len(got) == len(set(got)) == 180
    assert set(got) == expected


def test_payload_grid_without_empty_gripper():
    cfg = SampleConfig(masses=(0.2, 0.4), dimensions=((0.1, 0.02, 0.02),))
    P = payload_grid(cfg)
    np.testing.assert_array_equal(P, [[0.2, 0.1, 0.02, 0.02], [0.4, 0.1, 0.02, 0.02]])


# --------------------------------------------------------------------------------------
# velocity vectors
# --------------------------------------------------------------------------------------


def test_velocity_vectors_zero_first_then_within_limits():
    cfg = SampleConfig(velocity="vectors", n_velocities=50, seed=3)
    V = velocity_vectors(cfg, EnvelopeConfig(z_rate=0.3, body_rate=0.7, joint_rate=1.1))
    assert V.shape == (50, 6)
    np.testing.assert_array_equal(V[0], np.zeros(6))
    limits = np.array([0.3, 0.7, 0.7, 0.7, 1.1, 1.1])
    assert np.all(np.abs(V[1:]) <= limits)
    # drawn over the whole range, not a corner of it: each component spans most of it
    assert np.all(V[1:].max(axis=0) > 0.6 * limits) and np.all(V[1:].min(axis=0) < -0.6 * limits)


def test_velocity_vectors_are_seeded():
    a = velocity_vectors(SampleConfig(velocity="vectors", n_velocities=6, seed=11), ENV)
    b = velocity_vectors(SampleConfig(velocity="vectors", n_velocities=6, seed=11), ENV)
    c = velocity_vectors(SampleConfig(velocity="vectors", n_velocities=6, seed=12), ENV)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[1:], c[1:])
    np.testing.assert_array_equal(c[0], np.zeros(6))


def test_single_velocity_vector_is_zero():
    V = velocity_vectors(SampleConfig(velocity="vectors", n_velocities=1), ENV)
    np.testing.assert_array_equal(V, np.zeros((1, 6)))
    # box sampling: one configuration at rest (the bound covers the velocity box)
    np.testing.assert_array_equal(velocity_vectors(SampleConfig(), ENV), np.zeros((1, 6)))


# --------------------------------------------------------------------------------------
# sample(): layout, determinism, dynamics
# --------------------------------------------------------------------------------------


def test_small_grid_size_and_order(small_samples):
    s = small_samples
    g, n_p, n_v = SMALL.joint_grid, len(payload_grid(SMALL)), SMALL.n_velocities
    assert n_p == 1 + 2 * 2
    assert len(s.schedule) + s.n_invalid == g * g * n_p * n_v
    assert s.n_invalid == 0
    angles = np.linspace(ENV.joint_low, ENV.joint_high, g)
    # payload-major, then velocity vector, then joint grid (eps1-major)
    i = 0
    for pay in payload_grid(SMALL):
        for vel in velocity_vectors(SMALL, ENV):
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
    np.testing.assert_array_equal(s.velocities, velocity_vectors(SMALL, ENV))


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
    again = sample(ModelConfig(), ENV, SMALL)
    for name in ("schedule", "q", "qd", "payload", "M", "N", "G", "B", "velocities"):
        np.testing.assert_array_equal(getattr(again, name), getattr(small_samples, name), err_msg=name)
    assert again.n_invalid == small_samples.n_invalid


def test_sample_seed_changes_velocities_only():
    other = SMALL.model_copy(update={"seed": SMALL.seed + 1})
    a, b = sample(ModelConfig(), ENV, SMALL), sample(ModelConfig(), ENV, other)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.payload, b.payload)
    np.testing.assert_array_equal(a.M, b.M)  # M does not depend on velocities
    assert not np.allclose(a.qd, b.qd)


def test_progress_called_once_per_payload():
    calls = []
    sample(ModelConfig(), ENV, SMALL, progress=lambda *a: calls.append(a))
    n_p = len(payload_grid(SMALL))
    assert calls == [("sample", i + 1, n_p) for i in range(n_p)]


# --------------------------------------------------------------------------------------
# envelope_states (calibration, test set, Monte Carlo)
# --------------------------------------------------------------------------------------


def test_envelope_states_cover_the_envelope_uniformly_with_both_signs():
    env = EnvelopeConfig()
    n = 40_000
    st = envelope_states(env, n, seed=7)
    assert st.schedule.shape == (n, 12) and st.q.shape == (n, 6) and len(st) == n
    np.testing.assert_array_equal(st.q[:, 4:6], st.schedule[:, 0:2])
    np.testing.assert_array_equal(st.qd, st.schedule[:, 2:8])
    np.testing.assert_array_equal(st.payload, st.schedule[:, 8:12])
    low, high = envelope_ranges(env)
    assert np.all(st.schedule >= low) and np.all(st.schedule <= high)
    # attitude near hover, within the declared roll/pitch range; z = 0
    assert np.all(np.abs(st.q[:, 1:3]) <= env.attitude)
    np.testing.assert_array_equal(st.q[:, 0], 0.0)
    # every rate takes both signs, and is uniform over [-r, r]: mean 0, variance r^2/3,
    # each decile of the range holds 10 % (5 sigma binomial tolerance)
    r = np.asarray(env.rates)
    u = st.qd / r  # uniform on [-1, 1]
    assert np.all(u.min(axis=0) < -0.99) and np.all(u.max(axis=0) > 0.99)
    assert np.all(np.abs(u.mean(axis=0)) < 5 * np.sqrt(1 / 3 / n))
    np.testing.assert_allclose((u**2).mean(axis=0), 1 / 3, atol=5 * np.sqrt(4 / 45 / n))
    tol = 5 * np.sqrt(0.1 * 0.9 / n)
    for col in range(6):
        frac = np.histogram(u[:, col], bins=10, range=(-1, 1))[0] / n
        assert np.all(np.abs(frac - 0.1) < tol), col
    # joint angles uniform over the range
    for col in (4, 5):
        frac = np.histogram(st.q[:, col], bins=10, range=(env.joint_low, env.joint_high))[0] / n
        assert np.all(np.abs(frac - 0.1) < tol)
    # payload: the empty gripper with its declared share, else mass uniform on (0, mass_max]
    empty = st.payload[:, 0] == 0
    p = env.empty_fraction
    assert abs(empty.mean() - p) < 5 * np.sqrt(p * (1 - p) / n)
    np.testing.assert_array_equal(st.payload[empty, 1:], 0.0)
    m = st.payload[~empty, 0] / env.mass_max
    assert m.min() > 0 and m.max() <= 1
    frac = np.histogram(m, bins=10, range=(0, 1))[0] / len(m)
    assert np.all(np.abs(frac - 0.1) < 5 * np.sqrt(0.09 / len(m)))
    d = st.payload[~empty, 1:]
    assert np.all(d >= env.dims_low) and np.all(d <= env.dims_high)


def test_envelope_states_are_seeded_and_keyed_to_the_item():
    env = EnvelopeConfig()
    a = envelope_states(env, 50, seed=1).schedule
    np.testing.assert_array_equal(a, envelope_states(env, 50, seed=1).schedule)
    assert not np.allclose(a, envelope_states(env, 50, seed=2).schedule)
    b0 = envelope_states(env, 50, seed=(3, 0)).schedule
    b1 = envelope_states(env, 50, seed=(3, 1)).schedule
    np.testing.assert_array_equal(b0, envelope_states(env, 50, seed=(3, 0)).schedule)
    assert not np.allclose(b0, b1)


def test_envelope_states_are_off_the_training_grid(small_samples):
    st = envelope_states(ENV, 2000, seed=9)
    angles = np.unique(small_samples.q[:, 4])
    assert not np.isin(st.q[:, 4], angles).any() and not np.isin(st.q[:, 5], angles).any()
    nonempty = st.payload[:, 0] > 0
    assert not np.isin(st.payload[nonempty, 0], SMALL.masses).any()
