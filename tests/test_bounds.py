"""Local uncertainty bounds (``bound`` stage), held-out coverage and the scheduler lookup.

The key test recomputes gamma_m and gamma_a of every cluster from scratch, from the
arrays of ``samples.h5`` and ``clusters.h5`` written by the quick pipeline, with a plain
loop over clusters and members, ``scipy.linalg.sqrtm``, ``scipy.linalg.eigh`` (the
generalised problem ``M_hat v = lambda M v``), ``numpy.linalg.norm(., 2)`` and
``numpy.percentile``, and compares with ``bounds.h5``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import aerogs_cli.stages  # noqa: F401  (registers the stages)
from aerogs_cli.artifacts import read_artifact
from aerogs_cli.bounds import group_percentile, local_bounds, member_uncertainty, sqrtm_spd
from aerogs_cli.clustering import schedule_normalise
from aerogs_cli.config import Config, load_config
from aerogs_cli.control.scheduler import ScheduleLookup
from aerogs_cli.model import bias_forces, gravity, mass_matrix
from aerogs_cli.pipeline import run_stage
from aerogs_cli.sampling import random_states

from .conftest import QUICK

RTOL = 1e-9
COMBOS = [(nom, bias) for nom in ("mean", "centered") for bias in ("gravity", "constant")]


def _variant(base: Config, **bound) -> Config:
    data = base.model_dump()
    data["bound"].update(bound)
    return Config.model_validate(data)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The quick pipeline (sample, cluster, bound) for every nominal x bias."""
    base = load_config(QUICK)
    out = {}
    for nom, bias in COMBOS:
        cfg = _variant(base, nominal=nom, bias=bias)
        folder = tmp_path_factory.mktemp(f"quick-{nom}-{bias}")
        for stage in ("sample", "cluster", "bound"):
            run_stage(stage, cfg, folder)
        out[nom, bias] = {
            "cfg": cfg,
            "s": read_artifact(folder / "samples.h5", "sample"),
            "c": read_artifact(folder / "clusters.h5", "cluster"),
            "b": read_artifact(folder / "bounds.h5", "bound"),
        }
    return out


# --------------------------------------------------------------------------------------
# the independent recomputation
# --------------------------------------------------------------------------------------


def _reference(M, N_b, labels, p, nominal):
    """gamma_m / gamma_a per cluster, both formulations, by loops (see module docstring)."""
    K = int(labels.max()) + 1
    ref = {k: np.zeros(K) for k in ("s", "gm_paper", "ga_paper", "gm_norm", "ga_norm")}
    I = np.eye(6)
    for k in range(K):
        idx = np.flatnonzero(labels == k)
        M_hat = sum(M[i] for i in idx) / len(idx)
        N_hat = sum(N_b[i] for i in idx) / len(idx)
        if nominal == "centered":
            # eig(M^-1 M_hat) (= eig(R M^-1 R)) via the generalised symmetric problem
            lam = [scipy.linalg.eigh(M_hat, M[i], eigvals_only=True) for i in idx]
            l_lo = np.percentile([lv.min() for lv in lam], 100.0 - p)
            l_hi = np.percentile([lv.max() for lv in lam], p)
            s = 2.0 / (l_lo + l_hi)
        else:
            s = 1.0
        M_nom = s * M_hat
        R = np.real(scipy.linalg.sqrtm(M_nom))
        dm_p, da_p, dm_n, da_n = [], [], [], []
        for i in idx:
            Minv = np.linalg.inv(M[i])
            dm_p.append(np.linalg.norm(Minv @ M_nom - I, 2))
            da_p.append(np.linalg.norm(Minv @ (N_hat - N_b[i]), 2))
            dm_n.append(np.linalg.norm(R @ Minv @ R - I, 2))
            da_n.append(np.linalg.norm(R @ Minv @ (N_hat - N_b[i]), 2))
        ref["s"][k] = s
        ref["gm_paper"][k] = np.percentile(dm_p, p)
        ref["ga_paper"][k] = np.percentile(da_p, p)
        ref["gm_norm"][k] = np.percentile(dm_n, p)
        ref["ga_norm"][k] = np.percentile(da_n, p)
    return ref


@pytest.mark.parametrize("nominal,bias", COMBOS)
def test_bounds_match_independent_recomputation(runs, nominal, bias):
    r = runs[nominal, bias]
    s, c, b, cfg = r["s"], r["c"], r["b"], r["cfg"]
    assert b.attrs["nominal"] == nominal and b.attrs["bias"] == bias
    M, labels = s["M"], c["labels"]
    N_b = s["N"] - s["G"] if bias == "gravity" else s["N"]
    p = cfg.bound.percentile
    ref = _reference(M, N_b, labels, p, nominal)
    np.testing.assert_allclose(b["nominal_scale"], ref["s"], rtol=RTOL)
    np.testing.assert_allclose(b["gamma_m_paper"], ref["gm_paper"], rtol=RTOL)
    np.testing.assert_allclose(b["gamma_a_paper"], ref["ga_paper"], rtol=RTOL)
    np.testing.assert_allclose(b["gamma_m_normalized"], ref["gm_norm"], rtol=RTOL)
    np.testing.assert_allclose(b["gamma_a_normalized"], ref["ga_norm"], rtol=RTOL)
    # the driving formulation's copy
    f = cfg.bound.formulation
    np.testing.assert_array_equal(b["gamma_m"], b[f"gamma_m_{f}"])
    np.testing.assert_array_equal(b["gamma_a"], b[f"gamma_a_{f}"])
    assert b.attrs["n_certifiable"] == int((b["gamma_m"] < 1.0).sum())
    # one global model (K = 1)
    g = _reference(M, N_b, np.zeros(len(M), int), p, nominal)
    np.testing.assert_allclose(b["global/gamma_m_paper"], g["gm_paper"], rtol=RTOL)
    np.testing.assert_allclose(b["global/gamma_a_paper"], g["ga_paper"], rtol=RTOL)
    np.testing.assert_allclose(b["global/gamma_m_normalized"], g["gm_norm"], rtol=RTOL)
    np.testing.assert_allclose(b["global/gamma_a_normalized"], g["ga_norm"], rtol=RTOL)


@pytest.mark.parametrize("nominal,bias", COMBOS)
def test_nominal_models_are_member_means(runs, nominal, bias):
    s, c = runs[nominal, bias]["s"], runs[nominal, bias]["c"]
    labels, K = c["labels"], len(c["counts"])
    for k in range(K):
        idx = labels == k
        assert c["counts"][k] == idx.sum() > 0
        np.testing.assert_allclose(c["M_hat"][k], s["M"][idx].mean(axis=0), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(c["N_hat"][k], s["N"][idx].mean(axis=0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            c["N_hat_velocity"][k], (s["N"] - s["G"])[idx].mean(axis=0), rtol=1e-12, atol=1e-12
        )


def test_quick_paper_formulation_cannot_certify_normalized_can(runs):
    """On quick (default: centered nominal, gravity online), paper gamma_m >= 1 in every
    cluster and normalized gamma_m < 1 in every cluster.  For the other variants the
    numbers are printed (``-s``) rather than asserted: with the member-mean nominal the
    normalized bound exceeds 1 in some clusters (it is what the centering is for)."""
    for key, r in runs.items():
        b = r["b"]
        print(
            f"{key}: gamma_m paper {b['gamma_m_paper'].min():.3f}..{b['gamma_m_paper'].max():.3f}, "
            f"normalized {b['gamma_m_normalized'].min():.3f}..{b['gamma_m_normalized'].max():.3f}"
        )
        assert np.all(b["gamma_m_paper"] >= 1.0), key  # holds for all four variants
        assert np.all(b["gamma_m_paper"] >= b["gamma_m_normalized"]), key
    b = runs["centered", "gravity"]["b"]
    assert np.all(b["gamma_m_normalized"] < 1.0)
    assert b.attrs["n_certifiable"] == len(b["gamma_m"])
    b = runs["centered", "constant"]["b"]
    assert np.all(b["gamma_m_normalized"] < 1.0)


# --------------------------------------------------------------------------------------
# properties of the pieces
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("q", [0.0, 1.0, 12.5, 50.0, 90.0, 99.0, 100.0])
def test_group_percentile_equals_numpy_percentile(q):
    rng = np.random.default_rng(int(q * 10))
    k = 9
    sizes = np.r_[1, 2, 3, rng.integers(4, 60, k - 3)]
    labels = rng.permutation(np.repeat(np.arange(k), sizes))
    values = rng.normal(size=len(labels))
    values[:10] = np.round(values[:10], 1)  # a few ties
    values[labels == 4] = 0.5  # one constant group
    got = group_percentile(values, labels, k, q)
    for j in range(k):
        assert got[j] == pytest.approx(np.percentile(values[labels == j], q), rel=1e-13, abs=1e-15), j


def _spd(rng, n, spread=3.0):
    out = []
    for _ in range(n):
        Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
        out.append((Q * np.exp(rng.uniform(-spread, spread, 6))) @ Q.T)
    out = np.array(out)
    return 0.5 * (out + np.swapaxes(out, 1, 2))


def test_normalized_delta_m_has_the_paper_eigenvalues():
    rng = np.random.default_rng(11)
    M = _spd(rng, 40)
    M_hat = _spd(rng, 3)
    labels = rng.integers(0, 3, 40)
    N_b = rng.normal(size=(40, 6))
    N_hat = rng.normal(size=(3, 6))
    scale = np.array([1.0, 0.7, 1.3])
    mem = member_uncertainty(M, N_b, labels, M_hat, N_hat, scale)
    R = sqrtm_spd(M_hat)
    for i in range(40):
        k = labels[i]
        Rk = np.real(scipy.linalg.sqrtm(M_hat[k]))
        np.testing.assert_allclose(R[k], Rk, rtol=1e-9, atol=1e-12)
        paper = np.linalg.solve(M[i], M_hat[k]) - np.eye(6)  # not symmetric
        ev_paper = np.sort(np.real(np.linalg.eigvals(paper)))
        norm = Rk @ np.linalg.inv(M[i]) @ Rk - np.eye(6)  # symmetric
        ev_norm = np.linalg.eigvalsh(0.5 * (norm + norm.T))
        np.testing.assert_allclose(ev_norm, ev_paper, rtol=1e-8, atol=1e-10)
        # the stored eigenvalues are those of R M^-1 R (unscaled)
        np.testing.assert_allclose(mem.eig[i], ev_norm + 1.0, rtol=1e-8, atol=1e-10)
        # ||Delta_m|| (scaled): 2-norm of a symmetric matrix = largest |eigenvalue| ...
        dm_n = np.abs(scale[k] * (ev_paper + 1.0) - 1.0).max()
        assert mem.dm_normalized[i] == pytest.approx(dm_n, rel=1e-9)
        # ... and the non-symmetric paper matrix's 2-norm is at least its spectral radius
        dm_p = np.linalg.norm(np.linalg.solve(M[i], scale[k] * M_hat[k]) - np.eye(6), 2)
        assert mem.dm_paper[i] == pytest.approx(dm_p, rel=1e-9)
        assert mem.dm_paper[i] >= mem.dm_normalized[i] * (1 - 1e-12)
        # additive parts, with the scaled nominal's root sqrt(s) R
        r = N_hat[k] - N_b[i]
        assert mem.da_paper[i] == pytest.approx(np.linalg.norm(np.linalg.solve(M[i], r)), rel=1e-9)
        Rs = np.real(scipy.linalg.sqrtm(scale[k] * M_hat[k]))
        assert mem.da_normalized[i] == pytest.approx(np.linalg.norm(Rs @ np.linalg.solve(M[i], r)), rel=1e-9)


@pytest.mark.parametrize("bias", ["gravity", "constant"])
def test_centered_nominal_centres_the_spread_on_one(runs, bias):
    r = runs["centered", bias]
    s, c, b = r["s"], r["c"], r["b"]
    p = r["cfg"].bound.percentile
    labels, M = c["labels"], s["M"]
    for k in range(len(c["counts"])):
        idx = np.flatnonzero(labels == k)
        M_nom = b["nominal_scale"][k] * c["M_hat"][k]
        lam = np.array([scipy.linalg.eigh(M_nom, M[i], eigvals_only=True) for i in idx])
        lo = np.percentile(lam[:, 0], 100.0 - p)
        hi = np.percentile(lam[:, -1], p)
        assert lo < 1.0 < hi
        assert 1.0 - lo == pytest.approx(hi - 1.0, rel=1e-9)


def test_local_bounds_rejects_unknown_nominal():
    rng = np.random.default_rng(0)
    M = _spd(rng, 4)
    with pytest.raises(ValueError):
        local_bounds(M, np.zeros((4, 6)), np.zeros(4, int), M.mean(axis=0)[None], np.zeros((1, 6)), nominal="x")


# --------------------------------------------------------------------------------------
# held-out coverage
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("nominal,bias", COMBOS)
def test_coverage_datasets_reproduce_the_fractions(runs, nominal, bias):
    b = runs[nominal, bias]["b"]
    n = b.attrs["coverage_samples"]
    for name in ("centroids", "samples"):
        cl = b[f"coverage/{name}/cluster"]
        dm, da = b[f"coverage/{name}/delta_m"], b[f"coverage/{name}/delta_a"]
        em, ea = b[f"coverage/{name}/exceeded_m"], b[f"coverage/{name}/exceeded_a"]
        assert len(cl) == len(dm) == len(em) == n
        np.testing.assert_array_equal(em, dm > b["gamma_m"][cl])
        np.testing.assert_array_equal(ea, da > b["gamma_a"][cl])
        for key, val in ((f"coverage_exceed_m_{name}", em.mean()), (f"coverage_exceed_a_{name}", ea.mean())):
            assert 0.0 <= b.attrs[key] <= 1.0
            assert b.attrs[key] == pytest.approx(val, abs=1e-15)
    lk = b.attrs["coverage_lookup"]
    em, ea = b[f"coverage/{lk}/exceeded_m"], b[f"coverage/{lk}/exceeded_a"]
    assert b.attrs["coverage_exceed_m"] == pytest.approx(em.mean(), abs=1e-15)
    assert b.attrs["coverage_exceed_a"] == pytest.approx(ea.mean(), abs=1e-15)
    assert b.attrs["coverage_exceed_any"] == pytest.approx((em | ea).mean(), abs=1e-15)
    for key in ("coverage_exceed_m", "coverage_exceed_a", "coverage_exceed_any"):
        assert 0.0 <= b.attrs[key] <= 1.0


@pytest.mark.parametrize("nominal,bias", [("centered", "gravity"), ("mean", "constant")])
def test_coverage_states_and_deltas_independent(runs, nominal, bias):
    """The held-out states, their assignment and their actual uncertainty, recomputed."""
    r = runs[nominal, bias]
    s, c, b, cfg = r["s"], r["c"], r["b"], r["cfg"]
    low, high = np.asarray(s.attrs["schedule_low"]), np.asarray(s.attrs["schedule_high"])
    sched = b["coverage/schedule"]
    ref_sched = random_states(cfg.sample, low, high, cfg.bound.coverage_samples, cfg.bound.coverage_seed)[0]
    np.testing.assert_array_equal(sched, ref_sched)
    w = np.asarray(cfg.scheduler.weights)
    z = schedule_normalise(sched, low, high) * w
    # centroids lookup: nearest schedule centroid by brute force (compared by distance:
    # on quick two clusters have the same schedule centroid to 1e-15, a tie)
    d = np.linalg.norm(z[:, None, :] - c["schedule_centroids"][None] * w, axis=2)
    rows = np.arange(len(z))
    got = b["coverage/centroids/cluster"]
    np.testing.assert_allclose(d[rows, got], d.min(axis=1), rtol=1e-12)
    second = np.sort(d, axis=1)[:, 1]
    clear = second - d.min(axis=1) > 1e-9
    # ties come from the two empty-gripper clusters, drawn with the grid's empty share
    assert clear.mean() > 0.6
    np.testing.assert_array_equal(got[clear], d.argmin(axis=1)[clear])
    # samples lookup: the cluster of the nearest training sample
    zs = schedule_normalise(s["schedule"], low, high) * w
    ds = np.linalg.norm(z[:, None, :] - zs[None], axis=2)
    np.testing.assert_array_equal(b["coverage/samples/cluster"], c["labels"][ds.argmin(axis=1)])
    # actual uncertainty of each fresh state against its cluster (first 60 by a loop)
    q = np.zeros((len(sched), 6))
    q[:, 4:6] = sched[:, :2]
    qd, pay = sched[:, 2:8], sched[:, 8:12]
    M = mass_matrix(cfg.model, q, pay)
    N = bias_forces(cfg.model, q, qd, pay)
    if bias == "gravity":
        N = N - gravity(cfg.model, q, pay)
        N_hat = c["N_hat_velocity"]
    else:
        N_hat = c["N_hat"]
    f = cfg.bound.formulation
    for name in ("centroids", "samples"):
        cl = b[f"coverage/{name}/cluster"]
        for i in range(60):
            k = cl[i]
            M_nom = b["nominal_scale"][k] * c["M_hat"][k]
            Minv = np.linalg.inv(M[i])
            if f == "normalized":
                R = np.real(scipy.linalg.sqrtm(M_nom))
                dm = np.linalg.norm(R @ Minv @ R - np.eye(6), 2)
                da = np.linalg.norm(R @ Minv @ (N_hat[k] - N[i]))
            else:
                dm = np.linalg.norm(Minv @ M_nom - np.eye(6), 2)
                da = np.linalg.norm(Minv @ (N_hat[k] - N[i]))
            assert b[f"coverage/{name}/delta_m"][i] == pytest.approx(dm, rel=1e-8)
            assert b[f"coverage/{name}/delta_a"][i] == pytest.approx(da, rel=1e-8)


# --------------------------------------------------------------------------------------
# the scheduler lookup
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lookup_data(runs):
    r = runs["centered", "gravity"]
    s, c = r["s"], r["c"]
    low, high = np.asarray(s.attrs["schedule_low"]), np.asarray(s.attrs["schedule_high"])
    rng = np.random.default_rng(21)
    w = rng.uniform(0.2, 2.0, 12)
    w[5] = 0.0  # a variable that does not schedule
    query = random_states(r["cfg"].sample, low, high, 200, seed=99)[0]
    return s, c, low, high, w, query


def test_centroids_lookup_is_the_true_nearest_centroid(lookup_data):
    s, c, low, high, w, query = lookup_data
    cent = c["schedule_centroids"]
    lk = ScheduleLookup(low, high, cent, w, lookup="centroids", k=3, eps=1e-6)
    z = (query - low) / np.where(high > low, high - low, 1.0) * w
    d = np.array([[np.sqrt(((zi - cj * w) ** 2).sum()) for cj in cent] for zi in z])
    rows = np.arange(len(z))[:, None]
    top = lk.nearest(query)
    np.testing.assert_allclose(d[rows[:, 0], top], d.min(axis=1), rtol=1e-12)
    nb = lk.query(query)
    ds = np.sort(d, axis=1)
    np.testing.assert_allclose(nb.distances, ds[:, :3], rtol=1e-12)
    np.testing.assert_allclose(d[rows, nb.clusters], ds[:, :3], rtol=1e-12)
    # where the nearest centroids are not tied, the indices themselves
    clear = np.all(np.diff(ds[:, :4], axis=1) > 1e-9, axis=1)
    assert clear.mean() > 0.6  # ties: the two empty-gripper clusters (see above)
    np.testing.assert_array_equal(nb.clusters[clear], np.argsort(d, axis=1)[clear, :3])
    np.testing.assert_array_equal(top[clear], d.argmin(axis=1)[clear])
    np.testing.assert_allclose(nb.weights.sum(axis=1), 1.0, rtol=1e-12)
    inv = 1.0 / (nb.distances + 1e-6)
    np.testing.assert_allclose(nb.weights, inv / inv.sum(axis=1, keepdims=True), rtol=1e-12)


def _samples_lookup(lookup_data, k, n_candidates):
    s, c, low, high, w, query = lookup_data
    labels, sched = c["labels"], s["schedule"]
    lk = ScheduleLookup(
        low, high, c["schedule_centroids"], w, lookup="samples", k=k, eps=1e-6,
        samples_schedule=sched, labels=labels, n_candidates=n_candidates,
    )  # fmt: skip
    span = np.where(high > low, high - low, 1.0)
    z = (query - low) / span * w
    zs = (sched - low) / span * w
    D = np.linalg.norm(z[:, None, :] - zs[None], axis=2)  # (n, samples)
    return lk, D, labels, query


def _check_weights(nb, monotone=True):
    np.testing.assert_allclose(nb.weights.sum(axis=1), 1.0, rtol=1e-12)
    inv = 1.0 / (nb.distances + 1e-6)
    np.testing.assert_allclose(nb.weights * inv.sum(axis=1, keepdims=True), inv, rtol=1e-12)
    if monotone:
        assert np.all(np.diff(nb.weights, axis=1) <= 1e-15)  # nearer clusters weigh more


@pytest.mark.parametrize("n_candidates", [1, 16, 64, None])
def test_samples_lookup_k_nearest_distinct_clusters(lookup_data, n_candidates):
    """Whatever the initial candidate count, the lookup returns the k clusters whose
    nearest training samples are nearest, each at that sample's distance."""
    k = 4
    nc = len(lookup_data[0]["schedule"]) if n_candidates is None else n_candidates
    lk, D, labels, query = _samples_lookup(lookup_data, k, n_candidates=nc)
    K = int(labels.max()) + 1
    # each cluster's distance: that of its nearest training sample
    Dc = np.stack([D[:, labels == j].min(axis=1) for j in range(K)], axis=1)
    nb = lk.query(query)
    assert nb.clusters.shape == (len(query), k)
    for i in range(len(query)):
        assert len(set(nb.clusters[i])) == k  # k distinct clusters
        assert np.all(np.diff(nb.distances[i]) >= 0)  # ordered by distance
    np.testing.assert_allclose(nb.distances, np.take_along_axis(Dc, nb.clusters, axis=1), rtol=1e-12)
    np.testing.assert_array_equal(nb.clusters, np.argsort(Dc, axis=1)[:, :k])
    np.testing.assert_array_equal(lk.nearest(query), labels[D.argmin(axis=1)])
    _check_weights(nb)


def test_samples_lookup_k_capped_at_cluster_count(lookup_data):
    s, c, low, high, w, query = lookup_data
    K = len(c["counts"])
    lk = ScheduleLookup(
        low, high, c["schedule_centroids"], w, lookup="samples", k=K + 5,
        samples_schedule=s["schedule"], labels=c["labels"], n_candidates=8,
    )  # fmt: skip
    nb = lk.query(query[:20])
    assert nb.clusters.shape == (20, K)
    assert all(sorted(row) == list(range(K)) for row in nb.clusters)
    _check_weights(nb)
