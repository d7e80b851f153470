"""Calibrated bounds: the velocity-box bound and the split-conformal guarantee.

Two independent computations each: the quadratic-form bound against a brute-force
maximum over a dense velocity grid (and the polarised coefficients against the model's
N), and the calibration's coverage against fresh draws from a known distribution.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import beta as beta_dist

from aerogs_cli.design.bounds import VelocityBox, local_bounds
from aerogs_cli.design.calibration import calibrate, calibrate_block, min_calibration_size, pac_rank
from aerogs_cli.core.config import EnvelopeConfig, ModelConfig
from aerogs_cli.airframe import bias_forces, gravity, mass_matrix
from aerogs_cli.design.sampling import envelope_states
from aerogs_cli.design.velocity_box import box_bound, box_centre, quadratic_velocity_bias, velocity_coefficients

MODEL = ModelConfig()


@pytest.fixture(scope="module")
def configurations():
    st = envelope_states(EnvelopeConfig(), 60, seed=4)
    return st.q, st.payload


def test_polarised_coefficients_reproduce_the_velocity_part_of_n(configurations):
    q, P = configurations
    c = velocity_coefficients(MODEL, q, P)
    np.testing.assert_allclose(c, np.swapaxes(c, 1, 2), rtol=0, atol=0)  # symmetric in i, j
    rng = np.random.default_rng(0)
    qd = rng.uniform(-2, 2, size=(len(q), 6))
    Nv = bias_forces(MODEL, q, qd, P) - gravity(MODEL, q, P)
    np.testing.assert_allclose(quadratic_velocity_bias(c, qd), Nv, rtol=1e-10, atol=1e-11)


@pytest.mark.parametrize("rates", [EnvelopeConfig().rates, (0.5, 1.5, 1.5, 1.5, 1.5, 1.5), (0.0, 0.0, 0.0, 0.0, 1.5, 1.5)])
def test_box_bound_is_above_a_dense_brute_force_maximum(configurations, rates):
    q, P = configurations
    n = len(q)
    c = velocity_coefficients(MODEL, q, P)
    M = mass_matrix(MODEL, q, P)
    A = np.linalg.inv(M) * 3.0  # any error map
    rng = np.random.default_rng(1)
    residual = rng.normal(size=(n, 6))
    bound = box_bound(A, residual, c, rates)
    # brute force: 7^6 grid of the box, and its corners, plus 20,000 random velocities
    r = np.asarray(rates)
    g = np.linspace(-1, 1, 7)
    grid = np.stack(np.meshgrid(*[g] * 6, indexing="ij"), -1).reshape(-1, 6)
    grid = np.vstack([grid, rng.uniform(-1, 1, size=(20_000, 6))]) * r
    centre = box_centre(c, rates)
    best = np.zeros(n)
    for s in range(0, len(grid), 4000):
        qd = grid[s : s + 4000]
        Nv = np.einsum("gi,gj,nijk->ngk", qd, qd, c)
        err = np.einsum("nab,ngb->nga", A, residual[:, None] + centre[:, None] - Nv)
        best = np.maximum(best, np.linalg.norm(err, axis=-1).max(axis=1))
    assert np.all(bound >= best * (1 - 1e-12))
    # and it is a useful bound, not a vacuous one: within a factor of 2.5 of the maximum
    assert np.all(bound <= 2.5 * best)


def test_box_members_bound_every_velocity_of_the_box(configurations):
    # local_bounds with a velocity box: each member's additive norm covers actual states
    q, P = configurations
    env = EnvelopeConfig()
    n = len(q)
    M = mass_matrix(MODEL, q, P)
    G = gravity(MODEL, q, P)
    c = velocity_coefficients(MODEL, q, P)
    N_centre = box_centre(c, env.rates)  # velocity part at the box centre
    labels = np.zeros(n, dtype=np.int64)
    box = VelocityBox(MODEL, q, P, env.rates)
    lb = local_bounds(M, N_centre, labels, M.mean(axis=0)[None], N_centre.mean(axis=0)[None],
                      percentile=100.0, nominal="mean", box=box)  # fmt: skip
    rng = np.random.default_rng(2)
    for _ in range(20):
        qd = rng.uniform(-1, 1, size=(n, 6)) * np.asarray(env.rates)
        Nv = bias_forces(MODEL, q, qd, P) - G
        r = np.einsum("nij,nj->ni", np.linalg.inv(M), N_centre.mean(axis=0) - Nv)
        assert np.all(np.linalg.norm(r, axis=1) <= lb.members.da["paper"] * (1 + 1e-12))


def test_pac_rank_matches_the_beta_law():
    alpha, delta = 0.05, 0.1
    for n in (10, 44, 45, 100, 1000):
        r = pac_rank(n, alpha, delta)
        if n < min_calibration_size(alpha, delta):
            assert r == 0
            continue
        assert beta_dist.cdf(1 - alpha, r, n + 1 - r) <= delta
        if r > 1:
            assert beta_dist.cdf(1 - alpha, r - 1, n + 2 - r) > delta
    # the smallest size for which the largest score meets (alpha, delta)
    assert min_calibration_size(0.005, 0.025) == math.ceil(math.log(0.025) / math.log(0.995)) == 736


def test_calibration_covers_a_known_distribution():
    # two clusters with exponential scores of different scales; the training bound is 1
    alpha, delta = 0.02, 0.1
    scales = np.array([0.5, 2.0])
    rng = np.random.default_rng(3)
    trials = 200
    coverages = []
    for t in range(trials):
        cl = rng.integers(0, 2, size=800)
        s = rng.exponential(scales[cl])
        res = calibrate_block(s, cl, 2, alpha, delta)
        assert np.all(res.rank > 0)
        # true coverage of the calibrated bound, from the known law
        coverages.append(1 - np.exp(-res.factor / scales))
    cov = np.array(coverages)
    # per cluster: P(coverage < 1 - alpha) <= delta (binomial tolerance over 200 trials)
    for k in range(2):
        assert (cov[:, k] < 1 - alpha).mean() <= delta + 3 * math.sqrt(delta * (1 - delta) / trials)
    # and the factor never shrinks a bound
    assert np.all(cov >= 1 - np.exp(-1.0 / scales) - 1e-12)


def test_calibrate_draws_until_every_cluster_has_enough():
    calls = []

    def batch(i):
        calls.append(i)
        rng = np.random.default_rng(i)
        cl = np.where(rng.uniform(size=500) < 0.9, 0, 1)  # cluster 1 is rare
        return cl, rng.uniform(size=500), rng.uniform(size=500)

    cal = calibrate(batch, 2, alpha=0.02, delta=0.1, batch=500, max_states=100_000)
    need = min_calibration_size(0.01, 0.05)
    assert cal.m.count.min() >= need and len(cal.under_calibrated) == 0
    assert calls == list(range(len(calls)))
    # one batch fewer would not have been enough for the rare cluster
    short = sum((np.where(np.random.default_rng(i).uniform(size=500) < 0.9, 0, 1) == 1).sum() for i in calls[:-1])
    assert short < need
    # a cap below the need leaves the rare cluster under-calibrated, with its largest score
    capped = calibrate(batch, 2, alpha=0.02, delta=0.1, batch=500, max_states=1000)
    assert list(capped.under_calibrated) == [1] and capped.m.rank[1] == 0


def test_one_formulation_only_equals_its_part_of_the_full_computation(configurations):
    # calibration and validate score states in the driving formulation alone
    from aerogs_cli.design.bounds import member_uncertainty

    q, P = configurations
    M = mass_matrix(MODEL, q, P)
    rng = np.random.default_rng(5)
    N_b = rng.normal(size=(len(q), 6))
    labels = rng.integers(0, 3, size=len(q))
    M_hat = np.stack([M[labels == k].mean(axis=0) for k in range(3)])
    N_hat = rng.normal(size=(3, 6))
    scale = np.array([0.9, 1.0, 1.1])
    full = member_uncertainty(M, N_b, labels, M_hat, N_hat, scale)
    for name in full.dm:
        one = member_uncertainty(M, N_b, labels, M_hat, N_hat, scale, names=(name,))
        assert set(one.dm) == {name}
        np.testing.assert_array_equal(one.dm[name], full.dm[name])
        np.testing.assert_array_equal(one.da[name], full.da[name])
