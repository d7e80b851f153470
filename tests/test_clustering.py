"""Feature maps, standardisation, K-Means and the elbow rule.

Reference values are computed independently in this file (explicit loops,
``scipy.linalg.logm`` / ``expm``) or built into synthetic data whose answer is known
(a piecewise-linear SSE curve, blobs with a known number of centres).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg
from sklearn.datasets import make_blobs
from threadpoolctl import threadpool_limits

from aerogs_cli.design.clustering import (
    FeatureScaler,
    fit_kmeans,
    group_mean,
    logm_spd,
    max_chord_elbow,
    raw_features,
    sample_features,
    schedule_normalise,
    vech,
)
from aerogs_cli.core.config import EnvelopeConfig, ModelConfig, SampleConfig
from aerogs_cli.core.errors import InputError
from aerogs_cli.design.sampling import sample


@pytest.fixture(autouse=True)
def _one_thread():
    # K-Means on small data with OpenMP threads is dominated by thread start-up and,
    # on a busy 2-core machine, by spin-waiting: one thread is ~50x faster here.
    with threadpool_limits(1):
        yield


def _random_spd(rng, n, cond=1e3):
    """SPD 6x6 matrices with eigenvalues spread log-uniformly over ``cond``."""
    out = np.empty((n, 6, 6))
    for i in range(n):
        Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        lam = np.exp(rng.uniform(0.0, np.log(cond), 6)) * rng.uniform(0.01, 10.0)
        out[i] = (Q * lam) @ Q.T
        out[i] = 0.5 * (out[i] + out[i].T)
    return out


def _vech_loop(A):
    return np.array([[a[i, j] for i in range(6) for j in range(i, 6)] for a in A])


# --------------------------------------------------------------------------------------
# max_chord_elbow
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("knee", [3, 7, 12])
def test_elbow_of_piecewise_linear_curve(knee):
    k = np.arange(1, 21)
    # steep (slope -10) up to the knee, then shallow (slope -0.5)
    sse = np.where(k <= knee, 200.0 - 10.0 * (k - 1), 200.0 - 10.0 * (knee - 1) - 0.5 * (k - knee))
    assert max_chord_elbow(k, sse) == knee
    # invariant to the SSE's scale and offset (both axes are normalised)
    assert max_chord_elbow(k, 3.7 * sse + 1e4) == knee


def test_elbow_on_the_paper_sweep_grid():
    k = np.arange(10, 501, 10)
    knee = 120
    sse = np.where(k <= knee, 5e4 - 300.0 * (k - 10), 5e4 - 300.0 * (knee - 10) - 10.0 * (k - knee))
    assert max_chord_elbow(k, sse) == knee
    # unevenly spaced K values: the knee is still found (x is K, not the index)
    k2 = np.r_[1, 2, 4, 8, 16, 32, 64]
    sse2 = np.where(k2 <= 8, 100.0 - 12.0 * (k2 - 1), 16.0 - 0.1 * (k2 - 8))
    assert max_chord_elbow(k2, sse2) == 8


def test_elbow_needs_three_points():
    with pytest.raises(InputError):
        max_chord_elbow(np.array([1, 2]), np.array([2.0, 1.0]))


def _sse_sweep(X, ks, seed=0, n_init=10):
    return np.array([fit_kmeans(X, k, seed=seed, n_init=n_init).sse for k in ks])


def test_elbow_of_six_equidistant_blobs_is_six():
    # Six centres pairwise equidistant (a regular simplex): merging any two costs the
    # same, so SSE(K) falls linearly to K = 6 and is flat after it: the knee is exactly 6.
    X, _ = make_blobs(n_samples=600, centers=10.0 * np.eye(6), cluster_std=0.5, random_state=0)
    ks = np.arange(1, 16)
    sse = _sse_sweep(X, ks)
    assert max_chord_elbow(ks, sse) == 6


def test_elbow_of_six_random_blobs():
    # Six well-separated centres at random positions.  The max-chord rule picks the
    # last K at which the normalised SSE curve is still steeper than the chord (slope -1
    # in normalised units).  Merges of nearby centres cost little, so the last step
    # (5 -> 6) can remove less than 1/14 of the SSE range and the rule stops at 5:
    # tolerance -1, and the pick must satisfy the rule's local optimality condition.
    X, _ = make_blobs(n_samples=600, centers=6, n_features=4, cluster_std=0.5, center_box=(-20, 20), random_state=0)
    ks = np.arange(1, 16)
    sse = _sse_sweep(X, ks)
    k = max_chord_elbow(ks, sse)
    assert k in (5, 6)
    y = (sse - sse[-1]) / (sse[0] - sse[-1])
    dx = 1.0 / (len(ks) - 1)
    i = int(np.flatnonzero(ks == k)[0])
    assert y[i - 1] - y[i] >= dx  # the step into the elbow is steeper than the chord
    assert y[i] - y[i + 1] <= dx  # and the step out of it is shallower
    # SSE collapses at 6 (true structure found): K = 6 leaves < 1 % of SSE(1)
    assert sse[5] < 0.01 * sse[0] and sse[4] > 3 * sse[5]


# --------------------------------------------------------------------------------------
# feature maps
# --------------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:logm result may be inaccurate")
def test_logm_spd_matches_scipy():
    rng = np.random.default_rng(0)
    M = _random_spd(rng, 20, cond=1e4)
    L = logm_spd(M)
    for m, l in zip(M, L):
        ref = scipy.linalg.logm(m)
        np.testing.assert_allclose(l, np.real(ref), rtol=0, atol=1e-9 * max(1.0, np.abs(ref).max()))
        np.testing.assert_allclose(scipy.linalg.expm(l), m, rtol=1e-9, atol=1e-12 * np.abs(m).max())
        np.testing.assert_allclose(l, l.T, atol=1e-12)


def test_logm_spd_of_diagonal_and_identity():
    d = np.array([1e-3, 0.5, 1.0, 2.0, 10.0, 4e3])
    L = logm_spd(np.diag(d)[None])[0]
    np.testing.assert_allclose(L, np.diag(np.log(d)), atol=1e-12)
    np.testing.assert_allclose(logm_spd(np.eye(6)[None])[0], 0.0, atol=1e-14)


@pytest.mark.filterwarnings("ignore:logm result may be inaccurate")
def test_vech_and_raw_features():
    rng = np.random.default_rng(1)
    M = _random_spd(rng, 5)
    N = rng.normal(size=(5, 6))
    np.testing.assert_array_equal(vech(M), _vech_loop(M))
    X, block = raw_features(M, N, "paper")
    np.testing.assert_array_equal(X, np.hstack([_vech_loop(M), N]))
    np.testing.assert_array_equal(block, [0] * 21 + [1] * 6)
    Xi, _ = raw_features(M, N, "inertia")
    logs = np.array([np.real(scipy.linalg.logm(m)) for m in M])
    np.testing.assert_allclose(Xi[:, :21], _vech_loop(logs), atol=1e-9)
    np.testing.assert_array_equal(Xi[:, 21:], N)
    with pytest.raises(InputError):
        raw_features(M, N, "bogus")


def _scaler_data():
    rng = np.random.default_rng(2)
    X = rng.normal(size=(300, 27)) * rng.uniform(0.1, 50.0, 27) + rng.uniform(-5, 5, 27)
    X[:, 3] = 7.25  # constant inertia column
    X[:, 10] = 0.0  # constant zero column
    X[:, 24] = -3.0  # constant bias column
    block = np.r_[np.zeros(21, int), np.ones(6, int)]
    return X, block


def test_feature_scaler_drops_constant_columns_and_standardises():
    X, block = _scaler_data()
    sc = FeatureScaler.fit(X, block, 1.0)
    expected_keep = np.ones(27, bool)
    expected_keep[[3, 10, 24]] = False
    np.testing.assert_array_equal(sc.keep, expected_keep)
    Z = sc.transform(X)
    assert Z.shape == (300, 24)
    np.testing.assert_allclose(Z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(Z.std(axis=0), 1.0, rtol=1e-12)
    # an independent standardisation of the kept columns
    Xk = X[:, expected_keep]
    np.testing.assert_allclose(Z, (Xk - Xk.mean(axis=0)) / Xk.std(axis=0), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("w_n", [0.3, 2.5])
def test_feature_scaler_weight_scales_bias_distances_exactly(w_n):
    X, block = _scaler_data()
    Z1 = FeatureScaler.fit(X, block, 1.0).transform(X)
    sc = FeatureScaler.fit(X, block, w_n)
    Zw = sc.transform(X)
    kb = block[sc.keep] == 1
    assert kb.sum() == 5
    np.testing.assert_allclose(Zw[:, kb].std(axis=0), w_n, rtol=1e-12)
    # pairwise distances: bias block scaled by exactly w_n, inertia block unchanged
    i, j = np.triu_indices(len(X), 1)
    d1 = np.linalg.norm(Z1[i][:, kb] - Z1[j][:, kb], axis=1)
    dw = np.linalg.norm(Zw[i][:, kb] - Zw[j][:, kb], axis=1)
    np.testing.assert_allclose(dw, w_n * d1, rtol=1e-12)
    np.testing.assert_array_equal(Zw[:, ~kb], Z1[:, ~kb])
    # (raw - mean) / scale reproduces the features: the stored scale carries the weight
    np.testing.assert_allclose((X[:, sc.keep] - sc.mean) / sc.scale, Zw, rtol=0, atol=0)


def test_feature_scaler_zero_weight_drops_bias_block():
    X, block = _scaler_data()
    sc = FeatureScaler.fit(X, block, 0.0)
    assert not sc.keep[21:].any() and sc.keep[:21].sum() == 19
    with pytest.raises(InputError):
        FeatureScaler.fit(np.ones((10, 27)), block, 1.0)


@pytest.fixture(scope="module")
def small_set():
    # velocity vectors, so that N carries velocity terms that differ between samples
    cfg = SampleConfig(joint_grid=5, masses=(0.0, 0.5), dimensions=((0.3, 0.05, 0.05),), velocity="vectors", n_velocities=3)
    return sample(ModelConfig(), EnvelopeConfig(), cfg)


@pytest.mark.filterwarnings("ignore:logm result may be inaccurate")
@pytest.mark.parametrize(
    "kind,bias,w_n", [("inertia", "gravity", 0.3), ("inertia", "constant", 0.7), ("paper", "gravity", 0.3)]
)
def test_sample_features_independent(small_set, kind, bias, w_n):
    s = small_set
    Z, sc = sample_features(s.M, s.N, s.G, kind=kind, w_n=w_n, bias=bias)
    if kind == "inertia":
        top = _vech_loop(np.array([np.real(scipy.linalg.logm(m)) for m in s.M]))
        bot = s.N - s.G if bias == "gravity" else s.N
        w = w_n
    else:
        top, bot, w = _vech_loop(s.M), s.N, 1.0  # the paper map: always N, no weight
    raw = np.hstack([top, bot])
    std = raw.std(axis=0)
    keep = std > 1e-9 * np.maximum(1.0, np.abs(raw).max(axis=0))
    np.testing.assert_array_equal(sc.keep, keep)
    weight = np.r_[np.ones(21), np.full(6, w)][keep]
    ref = (raw[:, keep] - raw[:, keep].mean(axis=0)) / std[keep] * weight
    np.testing.assert_allclose(Z, ref, rtol=1e-7, atol=1e-7)


# --------------------------------------------------------------------------------------
# group_mean, fit_kmeans, schedule_normalise
# --------------------------------------------------------------------------------------


def test_group_mean_equals_loop():
    rng = np.random.default_rng(3)
    k = 7
    labels = rng.permutation(np.r_[np.arange(k), rng.integers(0, k, 193)])
    for shape in [(200,), (200, 4), (200, 6, 6)]:
        v = rng.normal(size=shape)
        got = group_mean(v, labels, k)
        assert got.shape == (k,) + shape[1:]
        for c in range(k):
            members = [v[i] for i in range(len(v)) if labels[i] == c]
            np.testing.assert_allclose(got[c], sum(members) / len(members), rtol=1e-12, atol=1e-14)


def test_fit_kmeans_rejects_k_above_n():
    X = np.random.default_rng(4).normal(size=(10, 3))
    with pytest.raises(InputError, match="exceeds the number of samples"):
        fit_kmeans(X, 11, seed=0)
    r = fit_kmeans(X, 10, seed=0)  # K = n is allowed: every point its own cluster
    assert sorted(r.labels.tolist()) == list(range(10)) and r.sse == pytest.approx(0.0, abs=1e-20)
    with pytest.raises(InputError):
        fit_kmeans(X, 3, seed=0, method="bogus")


def test_fit_kmeans_empty_cluster_is_an_input_error():
    X = np.repeat(np.array([[0.0, 0.0], [1.0, 1.0]]), 10, axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(InputError, match="empty"):
            fit_kmeans(X, 3, seed=0)


@pytest.mark.parametrize("method", ["full", "minibatch"])
def test_fit_kmeans_reproducible_and_consistent(method):
    X = np.random.default_rng(5).uniform(size=(800, 5))
    a = fit_kmeans(X, 20, seed=3, method=method, batch_size=256)
    b = fit_kmeans(X, 20, seed=3, method=method, batch_size=256)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.centroids, b.centroids)
    assert a.sse == b.sse
    c = fit_kmeans(X, 20, seed=4, method=method, batch_size=256)
    assert not np.array_equal(a.labels, c.labels)
    # centroids are member means, sse the within-cluster sum of squares (by a loop)
    sse = 0.0
    for j in range(20):
        members = X[a.labels == j]
        np.testing.assert_allclose(a.centroids[j], members.mean(axis=0), rtol=1e-12)
        sse += ((members - members.mean(axis=0)) ** 2).sum()
    assert a.sse == pytest.approx(sse, rel=1e-12)
    assert a.labels.dtype == np.int64 and a.labels.min() == 0 and a.labels.max() == 19


def test_schedule_normalise():
    s = np.array([[0.0, 5.0, 2.0], [1.0, 5.0, 4.0], [0.5, 5.0, 3.0]])
    z = schedule_normalise(s, s.min(axis=0), s.max(axis=0))
    np.testing.assert_allclose(z, [[0, 0, 0], [1, 0, 1], [0.5, 0, 0.5]])


def test_smooth_elbow_is_robust_to_kmeans_noise():
    """On a smooth SSE curve with a few percent of noise, the smoothed rule keeps the
    noise-free curve's elbow while the raw rule wanders (the situation of the paper grid)."""
    from aerogs_cli.design.clustering import max_chord_elbow, smooth_chord_elbow

    k = np.arange(10, 501, 10)
    clean = 1.3e5 * (k / 10.0) ** -0.55 * np.exp(-0.05 * np.log(k / 10.0) ** 2)
    truth = max_chord_elbow(k, clean)
    assert smooth_chord_elbow(k, clean) == truth
    raw, smooth = set(), set()
    for seed in range(20):
        noisy = clean * (1.0 + 0.02 * np.random.default_rng(seed).standard_normal(len(k)))
        raw.add(max_chord_elbow(k, noisy))
        smooth.add(smooth_chord_elbow(k, noisy))
    assert smooth == {truth}
    assert len(raw) > 1  # the raw rule is noise-sensitive here: the test would not prove anything otherwise


def test_empty_clusters_name_the_key_and_the_distinct_points():
    """More clusters than distinct feature points (an arm whose angles do not change the
    features): the error counts them and names the key that set K."""
    X = np.repeat(np.arange(6.0).reshape(3, 2), 20, axis=0)  # 60 samples, 3 distinct points
    with pytest.raises(InputError, match=r"60 samples, 3 distinct feature points\): lower elbow.k_max"):
        fit_kmeans(X, 5, seed=0, key="elbow.k_max")
    with pytest.raises(InputError, match=r"lower cluster.k or change the seed"):
        fit_kmeans(X, 5, seed=0)
    with pytest.raises(InputError, match=r"K = 61 exceeds the number of samples \(60\): lower elbow.k_max"):
        fit_kmeans(X, 61, seed=0, key="elbow.k_max")
