"""Local uncertainty bounds (``bound`` stage), their calibration and the scheduler lookup.

The key test recomputes the training gamma_m and gamma_a of every cluster from scratch,
from the arrays of ``samples.h5`` and ``clusters.h5`` written by the quick pipeline, with
a plain loop over clusters and members, ``scipy.linalg.sqrtm``, ``scipy.linalg.eigh`` (the
generalised problem ``M_hat v = lambda M v``), ``numpy.linalg.norm(., 2)`` and
``numpy.percentile``, and compares with ``bounds.h5``.  With box sampling the additive
norm of a member is its bound over the envelope's velocity box; the reference obtains
the quadratic form of the velocity part of N by a least-squares fit of the model's N at
random velocities (not by polarisation, as the library does).  The calibration is
recomputed from the envelope states it drew: brute-force dynamics-key assignment, the
actual errors, the scores and the order statistic of the Beta law.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import aerogs_cli.stages  # noqa: F401  (registers the stages)
from aerogs_cli.artifacts import read_artifact
from scipy.special import betainc

from aerogs_cli.design.bounds import centered_scale, envelope_scale, group_percentile, local_bounds, member_uncertainty
from aerogs_cli.design.formulations import sqrtm_spd
from aerogs_cli.core.config import Config, load_config
from aerogs_cli.design.lookups.dynamics import dynamics_key
from aerogs_cli.design.scheduler import ScheduleLookup
from aerogs_cli.validation.coverage import CENTERING_STREAM, state_uncertainty
from aerogs_cli.core.errors import InputError
from aerogs_cli.airframe import bias_forces, gravity, mass_matrix
from aerogs_cli.pipeline import run_stage
from aerogs_cli.design.sampling import envelope_states

from .conftest import QUICK

RTOL = 1e-9
COMBOS = [(nom, bias) for nom in ("mean", "centered") for bias in ("gravity", "constant")]
# and the paper's velocity vectors (no box: the bounds are percentiles over the samples)
VECTORS = ("centered", "gravity", "vectors")
# the default nominal: centred on the members and fresh envelope states
ENVELOPE = ("envelope", "gravity")
RUNS = [(nom, bias, "box") for nom, bias in COMBOS] + [VECTORS, (*ENVELOPE, "box")]


def _variant(base: Config, velocity: str = "box", **bound) -> Config:
    data = base.model_dump()
    data["bound"].update(bound)
    data["sample"]["velocity"] = velocity
    return Config.model_validate(data)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The quick pipeline (sample, cluster, bound) for every nominal x bias (box), and
    one with velocity vectors; keyed by (nominal, bias) for box, ``VECTORS`` for vectors."""
    base = load_config(QUICK)
    out = {}
    for nom, bias, velocity in RUNS:
        cfg = _variant(base, velocity, nominal=nom, bias=bias)
        folder = tmp_path_factory.mktemp(f"quick-{nom}-{bias}-{velocity}")
        for stage in ("sample", "cluster", "bound"):
            run_stage(stage, cfg, folder)
        out[(nom, bias) if velocity == "box" else VECTORS] = {
            "cfg": cfg,
            "s": read_artifact(folder / "samples.h5", "sample"),
            "c": read_artifact(folder / "clusters.h5", "cluster"),
            "b": read_artifact(folder / "bounds.h5", "bound"),
        }
    return out


# --------------------------------------------------------------------------------------
# the independent recomputation
# --------------------------------------------------------------------------------------


def _fitted_velocity_form(model, q, payload, rng):
    """Coefficients c (n, 6, 6, 6) of N - G as a quadratic form in q_dot, by least squares
    over 40 random velocities per member (21 monomials; exact to rounding)."""
    n, nv = len(q), 40
    qd = rng.uniform(-2.0, 2.0, size=(nv, 6))
    iu = [(i, j) for i in range(6) for j in range(i, 6)]
    X = np.stack([qd[:, i] * qd[:, j] for i, j in iu], axis=1)  # (nv, 21)
    G = gravity(model, q, payload)
    Y = np.stack([bias_forces(model, q, np.broadcast_to(v, (n, 6)), payload) - G for v in qd], axis=1)  # (n, nv, 6)
    coef = np.stack([np.linalg.lstsq(X, Y[m], rcond=None)[0] for m in range(n)])  # (n, 21, 6)
    c = np.zeros((n, 6, 6, 6))
    for t, (i, j) in enumerate(iu):
        if i == j:
            c[:, i, i] = coef[:, t]
        else:
            c[:, i, j] = c[:, j, i] = 0.5 * coef[:, t]
    return c


def _box_norm(A, residual, c, r):
    """``||A residual|| + sum_i (r_i^2/2) ||A c_ii|| + sum_{i<j} 2 r_i r_j ||A c_ij||`` (one member)."""
    out = np.linalg.norm(A @ residual)
    for i in range(6):
        out += r[i] ** 2 / 2.0 * np.linalg.norm(A @ c[i, i])
        for j in range(i + 1, 6):
            out += 2.0 * r[i] * r[j] * np.linalg.norm(A @ c[i, j])
    return out


def _reference(M, N_b, labels, p, nominal, box=None):
    """gamma_m / gamma_a per cluster, both formulations, by loops (see module docstring).

    ``box = (c, rates)``: the additive norm of a member is its bound over the box
    (``N_b`` at the box centre)."""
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
            dm_n.append(np.linalg.norm(R @ Minv @ R - I, 2))
            if box is None:
                da_p.append(np.linalg.norm(Minv @ (N_hat - N_b[i]), 2))
                da_n.append(np.linalg.norm(R @ Minv @ (N_hat - N_b[i]), 2))
            else:
                c, r = box
                da_p.append(_box_norm(Minv, N_hat - N_b[i], c[i], r))
                da_n.append(_box_norm(R @ Minv, N_hat - N_b[i], c[i], r))
        ref["s"][k] = s
        ref["gm_paper"][k] = np.percentile(dm_p, p)
        ref["ga_paper"][k] = np.percentile(da_p, p)
        ref["gm_norm"][k] = np.percentile(dm_n, p)
        ref["ga_norm"][k] = np.percentile(da_n, p)
    return ref


def _bias(s, bias):
    """The members' bias in the bound's bias model, at the velocity box centre."""
    return s["N_center"] - s["G"] if bias == "gravity" else s["N_center"]


@pytest.mark.parametrize("key", COMBOS + [VECTORS], ids=lambda k: "-".join(k))
def test_bounds_match_independent_recomputation(runs, key):
    r = runs[key]
    s, c, b, cfg = r["s"], r["c"], r["b"], r["cfg"]
    nominal, bias = key[:2]
    velocity = cfg.sample.velocity
    assert b.attrs["nominal"] == nominal and b.attrs["bias"] == bias and b.attrs["velocity"] == velocity
    M, labels = s["M"], c["labels"]
    if velocity == "box":
        assert np.all(s["qd"] == 0.0)  # configurations at rest
        cfit = _fitted_velocity_form(cfg.model, s["q"], s["payload"], np.random.default_rng(5))
        rates = np.asarray(cfg.envelope.rates)
        # N_center = G + sum_i (r_i^2 / 2) c_ii: the centre of the range of N over the box
        centre = np.einsum("i,nik->nk", rates**2 / 2.0, cfit[:, np.arange(6), np.arange(6)])
        np.testing.assert_allclose(s["N_center"], s["G"] + centre, rtol=1e-9, atol=1e-9)
        box = (cfit, rates)
    else:
        np.testing.assert_array_equal(s["N_center"], s["N"])
        box = None
    N_b = _bias(s, bias)
    p = cfg.bound.percentile
    ref = _reference(M, N_b, labels, p, nominal, box)
    np.testing.assert_allclose(b["nominal_scale"], ref["s"], rtol=RTOL)
    np.testing.assert_allclose(b["gamma_m_paper"], ref["gm_paper"], rtol=RTOL)
    np.testing.assert_allclose(b["gamma_a_paper"], ref["ga_paper"], rtol=1e-7 if box else RTOL)
    np.testing.assert_allclose(b["gamma_m_normalized"], ref["gm_norm"], rtol=RTOL)
    np.testing.assert_allclose(b["gamma_a_normalized"], ref["ga_norm"], rtol=1e-7 if box else RTOL)
    # the driving formulation's training copy, and its calibrated bounds
    f = cfg.bound.formulation
    np.testing.assert_array_equal(b["gamma_m_train"], b[f"gamma_m_{f}"])
    np.testing.assert_array_equal(b["gamma_a_train"], b[f"gamma_a_{f}"])
    np.testing.assert_array_equal(b["gamma_m"], b["gamma_m_train"] * b["calibration/factor_m"])
    np.testing.assert_array_equal(b["gamma_a"], b["gamma_a_train"] * b["calibration/factor_a"])
    assert b.attrs["n_certifiable"] == int((b["gamma_m"] < 1.0).sum())
    # one global model (K = 1): member means, training bounds, calibrated ones above them
    g = _reference(M, N_b, np.zeros(len(M), int), p, nominal, box)
    np.testing.assert_allclose(b["global/M_hat"][0], M.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(b["global/N_hat"][0], N_b.mean(axis=0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b["global/nominal_scale"], g["s"], rtol=RTOL)
    np.testing.assert_allclose(b["global/gamma_m_paper"], g["gm_paper"], rtol=RTOL)
    np.testing.assert_allclose(b["global/gamma_a_paper"], g["ga_paper"], rtol=1e-7 if box else RTOL)
    np.testing.assert_allclose(b["global/gamma_m_normalized"], g["gm_norm"], rtol=RTOL)
    np.testing.assert_allclose(b["global/gamma_a_normalized"], g["ga_norm"], rtol=1e-7 if box else RTOL)
    assert np.all(b["global/gamma_m"] >= b[f"global/gamma_m_{f}"])
    assert np.all(b["global/gamma_a"] >= b[f"global/gamma_a_{f}"])


@pytest.mark.parametrize("nominal,bias", COMBOS)
def test_nominal_models_are_member_means(runs, nominal, bias):
    s, c = runs[nominal, bias]["s"], runs[nominal, bias]["c"]
    labels, K = c["labels"], len(c["counts"])
    for k in range(K):
        idx = labels == k
        assert c["counts"][k] == idx.sum() > 0
        np.testing.assert_allclose(c["M_hat"][k], s["M"][idx].mean(axis=0), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(c["N_hat"][k], s["N_center"][idx].mean(axis=0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            c["N_hat_velocity"][k], (s["N_center"] - s["G"])[idx].mean(axis=0), rtol=1e-12, atol=1e-12
        )


def test_quick_paper_formulation_cannot_certify_normalized_can(runs):
    """On quick, the paper gamma_m (training) is >= 1 in every cluster for every variant,
    and never below the normalized one.  With the default (centered nominal, gravity
    online) the normalized training gamma_m is below 1 in most clusters; the calibrated
    bounds are what decides certifiability.  The numbers are printed (``-s``)."""
    for key, r in runs.items():
        b = r["b"]
        print(
            f"{key}: gamma_m paper {b['gamma_m_paper'].min():.3f}..{b['gamma_m_paper'].max():.3f}, "
            f"normalized {b['gamma_m_normalized'].min():.3f}..{b['gamma_m_normalized'].max():.3f}, "
            f"calibrated {b['gamma_m'].min():.3f}..{b['gamma_m'].max():.3f}"
        )
        assert np.all(b["gamma_m_paper"] >= 1.0), key  # holds for all variants
        assert np.all(b["gamma_m_paper"] >= b["gamma_m_normalized"]), key
    for key in (("centered", "gravity"), ("centered", "constant")):
        b = runs[key]["b"]
        assert (b["gamma_m_normalized"] < 1.0).mean() >= 0.75, key
        assert 0 < b.attrs["n_certifiable"] <= int((b["gamma_m_train"] < 1.0).sum()), key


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
        assert mem.dm["normalized"][i] == pytest.approx(dm_n, rel=1e-9)
        # ... and the non-symmetric paper matrix's 2-norm is at least its spectral radius
        dm_p = np.linalg.norm(np.linalg.solve(M[i], scale[k] * M_hat[k]) - np.eye(6), 2)
        assert mem.dm["paper"][i] == pytest.approx(dm_p, rel=1e-9)
        assert mem.dm["paper"][i] >= mem.dm["normalized"][i] * (1 - 1e-12)
        # additive parts, with the scaled nominal's root sqrt(s) R
        r = N_hat[k] - N_b[i]
        assert mem.da["paper"][i] == pytest.approx(np.linalg.norm(np.linalg.solve(M[i], r)), rel=1e-9)
        Rs = np.real(scipy.linalg.sqrtm(scale[k] * M_hat[k]))
        assert mem.da["normalized"][i] == pytest.approx(np.linalg.norm(Rs @ np.linalg.solve(M[i], r)), rel=1e-9)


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


def test_envelope_nominal_recomputed_from_its_centering_states(runs):
    """``nominal = "envelope"``: the centering states (their own seed stream, not the
    calibration batches), their lookup cluster and ``eig(R M^-1 R)`` recomputed with a
    generalised eigensolver; the scale centres the spread of the members (all of them) and
    of the states (at the calibrated level) on 1."""
    r = runs[ENVELOPE]
    s, c, b, cfg = r["s"], r["c"], r["b"], r["cfg"]
    bc, sc = cfg.bound, cfg.scheduler
    n_b = -(-bc.centering_states // bc.calibration_batch)
    assert b.attrs["centering_states"] == n_b * bc.calibration_batch
    states = [envelope_states(cfg.envelope, bc.calibration_batch, (bc.calibration_seed, i, CENTERING_STREAM))
              for i in range(n_b)]  # fmt: skip
    cal0 = envelope_states(cfg.envelope, bc.calibration_batch, (bc.calibration_seed, 0))
    assert not np.allclose(states[0].q, cal0.q)  # a stream apart from the calibration states
    q = np.concatenate([st.q for st in states])
    pay = np.concatenate([st.payload for st in states])
    sched = np.concatenate([st.schedule for st in states])
    lookup = ScheduleLookup(s.attrs["schedule_low"], s.attrs["schedule_high"], c["schedule_centroids"], sc.weights,
                            lookup=sc.lookup, k=1, eps=sc.eps, samples_schedule=s["schedule"],
                            labels=c["labels"], n_candidates=sc.n_candidates)  # fmt: skip
    cl = lookup.nearest(sched)
    K = len(c["counts"])
    M_hat, labels = c["M_hat"], c["labels"]
    pc = 100.0 * (1.0 - bc.alpha / 2.0)
    # plain loop on a subset of clusters: eig(R M^-1 R) = generalised eigenvalues of (M_hat, M)
    rng = np.random.default_rng(5)
    for k in rng.choice(K, size=min(K, 6), replace=False):
        mem = np.flatnonzero(labels == k)
        own = np.flatnonzero(cl == k)
        lm = np.array([scipy.linalg.eigh(M_hat[k], s["M"][i], eigvals_only=True)[[0, -1]] for i in mem])
        Ms = mass_matrix(cfg.model, q[own], pay[own])
        ls = np.array([scipy.linalg.eigh(M_hat[k], Ms[j], eigvals_only=True)[[0, -1]] for j in range(len(own))])
        both = np.vstack([lm, ls])
        lo = min(lm[:, 0].min(), np.percentile(both[:, 0], 100.0 - pc))
        hi = max(lm[:, 1].max(), np.percentile(both[:, 1], pc))
        assert b["nominal_scale"][k] == pytest.approx(2.0 / (lo + hi), rel=1e-8), k
        # every member inside the centred spread, which the states' tail widens or shifts
        g = (hi - lo) / (hi + lo)
        sl = b["nominal_scale"][k] * lm
        assert np.all(sl >= 1.0 - g - 1e-12) and np.all(sl <= 1.0 + g + 1e-12)


def test_envelope_scale_follows_states_the_members_miss():
    """Synthetic: fresh states whose eigenvalues lie above every member's move the centre up
    (the members-only centring would leave them outside); every member stays inside."""
    rng = np.random.default_rng(3)
    K, n = 3, 200
    labels = np.repeat(np.arange(K), n // K + 1)[:n]
    lo_m = rng.uniform(0.7, 0.9, n)
    eig = np.column_stack([lo_m, lo_m + rng.uniform(0.1, 0.3, n)])  # members in [0.7, 1.2]
    cl = np.repeat(np.arange(K), 2000)
    st = np.column_stack([rng.uniform(0.8, 1.0, len(cl)), rng.uniform(1.2, 1.6, len(cl))])
    st[cl == 2] = np.column_stack([rng.uniform(0.8, 0.9, 2000), rng.uniform(1.0, 1.1, 2000)])  # inside the members
    s_env = envelope_scale(eig, labels, cl, st, K, 99.0)
    s_mem = centered_scale(eig, labels, K, 99.0)
    assert np.all(s_env[:2] < s_mem[:2])  # centred higher: a smaller scale
    for k in range(K):
        m = labels == k
        lo, hi = min(eig[m, 0].min(), np.percentile(np.r_[eig[m, 0], st[cl == k, 0]], 1.0)), \
            max(eig[m, 1].max(), np.percentile(np.r_[eig[m, 1], st[cl == k, 1]], 99.0))
        g = (hi - lo) / (hi + lo)
        assert np.all(np.abs(s_env[k] * eig[m] - 1.0) <= g + 1e-12)
        # the states' tail fits too: at most 1 % of them outside on each side
        assert np.mean(s_env[k] * st[cl == k, 1] > 1.0 + g + 1e-12) <= 0.011
    assert s_env[2] == pytest.approx(2.0 / (eig[labels == 2, 0].min() + eig[labels == 2, 1].max()))


@pytest.mark.parametrize("nominal, message", [("envelope", "needs the centering states"), ("x", "unknown nominal 'x'")])
def test_local_bounds_refuses_a_nominal_it_cannot_compute(nominal, message):
    """"envelope" without its centering states, and an unknown name, each with its reason."""
    rng = np.random.default_rng(0)
    M = _spd(rng, 4)
    with pytest.raises(ValueError, match=message):
        local_bounds(M, np.zeros((4, 6)), np.zeros(4, int), M.mean(axis=0)[None], np.zeros((1, 6)), percentile=99.0,
                     nominal=nominal)  # fmt: skip


# --------------------------------------------------------------------------------------
# calibration on held-out envelope states
# --------------------------------------------------------------------------------------


def _key(schedule):
    """The dynamics key, written out: joints, sqrt(m_p) and the roots of the central inertias."""
    m, a, bb, cc = (schedule[:, i] for i in (8, 9, 10, 11))
    return np.column_stack([schedule[:, 0], schedule[:, 1],
                            np.sqrt(m), np.sqrt(m * (bb**2 + cc**2) / 12), np.sqrt(m * (a**2 + cc**2) / 12),
                            np.sqrt(m * (a**2 + bb**2) / 12)])  # fmt: skip


def _brute_dynamics_nearest(train_schedule, labels, query, weights, chunk=2000):
    """Clusters of each query's nearest training samples in the weighted, range-normalised
    key: a boolean (n, K) of the clusters at the least distance (several where training
    samples share a key, as with velocity vectors: velocities are not in the key)."""
    kt, kq = _key(train_schedule), _key(query)
    lo, hi = kt.min(axis=0), kt.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    w = np.asarray(weights)[[0, 1, 8, 9, 10, 11]]
    zt, zq = (kt - lo) / span * w, (kq - lo) / span * w
    K = int(labels.max()) + 1
    out = np.zeros((len(query), K), dtype=bool)
    for s in range(0, len(query), chunk):
        d = ((zq[s : s + chunk, None, :] - zt[None]) ** 2).sum(axis=2)
        tied = d <= d.min(axis=1, keepdims=True) * (1 + 1e-9) + 1e-300
        for j in range(K):
            out[s : s + chunk, j] = tied[:, labels == j].any(axis=1)
    return out


def _pac_rank(n, alpha, delta):
    """Smallest r with P(Beta(r, n + 1 - r) < 1 - alpha) <= delta (0 if none), by a scan."""
    for r in range(1, n + 1):
        if betainc(r, n + 1 - r, 1.0 - alpha) <= delta:
            return r
    return 0


@pytest.mark.parametrize("key", [("centered", "gravity"), ("mean", "constant"), VECTORS, ENVELOPE], ids=lambda k: "-".join(k))
def test_calibration_recomputed_from_its_states(runs, key):
    """The calibration states (seeded batches over the envelope), their assignment by the
    scheduler's lookup, their actual errors and scores, and the order statistic chosen per
    cluster: recomputed independently, they reproduce ``calibration/*`` and ``gamma_*``."""
    r = runs[key]
    s, c, b, cfg = r["s"], r["c"], r["b"], r["cfg"]
    bc, sc = cfg.bound, cfg.scheduler
    assert sc.lookup == b.attrs["calibration_lookup"] == "dynamics"
    K = len(c["counts"])
    n_states = int(b.attrs["calibration_states"])
    assert n_states % bc.calibration_batch == 0 and n_states <= max(bc.calibration_max, bc.calibration_batch)
    n_batches = n_states // bc.calibration_batch
    states = [envelope_states(cfg.envelope, bc.calibration_batch, (bc.calibration_seed, i)) for i in range(n_batches)]
    sched = np.concatenate([st.schedule for st in states])
    q = np.concatenate([st.q for st in states])
    qd = np.concatenate([st.qd for st in states])
    pay = np.concatenate([st.payload for st in states])
    # the states lie in the envelope, off the training grid
    e = cfg.envelope
    assert np.all(np.abs(q[:, 1:3]) <= e.attitude) and np.all((q[:, 4:6] >= e.joint_low) & (q[:, 4:6] <= e.joint_high))
    assert np.all(np.abs(qd) <= np.asarray(e.rates)) and np.all(pay[:, 0] <= e.mass_max)
    # the scheduler's assignment is the cluster of a nearest sample in the dynamics key
    lookup = ScheduleLookup(s.attrs["schedule_low"], s.attrs["schedule_high"], c["schedule_centroids"], sc.weights,
                            lookup="dynamics", k=1, eps=sc.eps, samples_schedule=s["schedule"],
                            labels=c["labels"], n_candidates=sc.n_candidates)  # fmt: skip
    cl = lookup.nearest(sched)
    tied = _brute_dynamics_nearest(s["schedule"], c["labels"], sched, sc.weights)
    assert tied[np.arange(len(cl)), cl].all()
    if cfg.sample.velocity == "box":  # one configuration per key: no ties
        assert np.all(tied.sum(axis=1) == 1)
    count = np.bincount(cl, minlength=K)
    np.testing.assert_array_equal(b["calibration/count"], count)
    need = int(b.attrs["calibration_required"])
    alpha, delta = b.attrs["alpha"], b.attrs["delta"]
    assert need == int(np.ceil(np.log(delta / 2) / np.log(1 - alpha / 2)))
    if b.attrs["n_under_calibrated"] == 0:
        assert count.min() >= need
        # and the draw stopped at the first batch after which every cluster had enough
        if n_batches > 1:
            assert np.bincount(cl[: n_states - bc.calibration_batch], minlength=K).min() < need
    else:
        assert b.attrs["n_under_calibrated"] == int((count < need).sum())
    # actual errors: library vectorised for all; a plain loop for the first 40 states
    gravity_online = bc.bias == "gravity"
    N_hat_b = c["N_hat_velocity"] if gravity_online else c["N_hat"]

    class St:  # the slice of the states the library function takes
        pass

    st = St()
    st.q, st.qd, st.payload = q, qd, pay
    dm, da = state_uncertainty(cfg.model, st, cl, c["M_hat"], N_hat_b, b["nominal_scale"],
                               formulation=bc.formulation, gravity_online=gravity_online)  # fmt: skip
    M = mass_matrix(cfg.model, q[:40], pay[:40])
    N = bias_forces(cfg.model, q[:40], qd[:40], pay[:40])
    if gravity_online:
        N = N - gravity(cfg.model, q[:40], pay[:40])
    assert bc.formulation == "normalized"
    for i in range(40):
        k = cl[i]
        R = np.real(scipy.linalg.sqrtm(b["nominal_scale"][k] * c["M_hat"][k]))
        Minv = np.linalg.inv(M[i])
        assert dm[i] == pytest.approx(np.linalg.norm(R @ Minv @ R - np.eye(6), 2), rel=1e-8)
        assert da[i] == pytest.approx(np.linalg.norm(R @ Minv @ (N_hat_b[k] - N[i])), rel=1e-8)
    # the order statistic per cluster and block, alpha / 2 and delta / 2 each
    for block, score in (("m", dm / b["gamma_m_train"][cl]), ("a", da / b["gamma_a_train"][cl])):
        factor, rank = b[f"calibration/factor_{block}"], b[f"calibration/rank_{block}"]
        assert np.all(factor >= 1.0)
        for k in range(K):
            sk = np.sort(score[cl == k])
            rk = _pac_rank(len(sk), alpha / 2, delta / 2)
            assert rank[k] == rk, (block, k)
            pick = sk[rk - 1] if rk else sk[-1]
            assert factor[k] == pytest.approx(max(1.0, pick), rel=1e-9), (block, k)
            # at least 1 - alpha/2 of this cluster's calibration states inside the bound
            assert np.mean(sk <= factor[k] * (1 + 1e-12)) >= 1 - alpha / 2


def test_calibration_attrs_and_guarantee_levels(runs):
    for key, r in runs.items():
        b, bc = r["b"], r["cfg"].bound
        assert b.attrs["alpha"] == bc.alpha and b.attrs["delta"] == bc.delta, key
        assert b.attrs["calibration_seed"] == bc.calibration_seed, key
        assert b["calibration/count"].sum() == b.attrs["calibration_states"], key
        for block in ("m", "a"):
            rank, count = b[f"calibration/rank_{block}"], b["calibration/count"]
            # a rank is chosen exactly where the cluster holds enough scores, and below n
            enough = count >= b.attrs["calibration_required"]
            np.testing.assert_array_equal(rank > 0, enough)
            assert np.all(rank <= count)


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
    query = envelope_states(r["cfg"].envelope, 200, seed=99).schedule
    return s, c, low, high, w, query


def test_centroids_lookup_is_the_true_nearest_centroid(lookup_data):
    s, c, low, high, w, query = lookup_data
    cent = c["schedule_centroids"]
    lk = ScheduleLookup(low, high, cent, w, lookup="centroids", k=3, eps=1e-6, n_candidates=1)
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


@pytest.mark.parametrize("lookup", ["samples", "centroids", "dynamics"])
def test_lookup_k_outside_one_to_K_is_refused(lookup_data, lookup):
    s, c, low, high, w, query = lookup_data
    K = len(c["counts"])
    kw = dict(eps=1e-6, samples_schedule=s["schedule"], labels=c["labels"], n_candidates=8)
    for k in (0, K + 1, K + 5):
        with pytest.raises(InputError, match="k = "):
            ScheduleLookup(low, high, c["schedule_centroids"], w, lookup=lookup, k=k, **kw)
    # k = K is allowed and blends every cluster
    lk = ScheduleLookup(low, high, c["schedule_centroids"], w, lookup=lookup, k=K, **kw)
    nb = lk.query(query[:20])
    assert nb.clusters.shape == (20, K)
    assert all(sorted(row) == list(range(K)) for row in nb.clusters)
    _check_weights(nb)


def test_lookup_unknown_name_or_missing_samples_is_refused(lookup_data):
    s, c, low, high, w, query = lookup_data
    with pytest.raises(InputError, match="unknown scheduler lookup"):
        ScheduleLookup(low, high, c["schedule_centroids"], w, lookup="nearest", k=1, eps=1e-6, n_candidates=8)
    for name in ("samples", "dynamics"):
        with pytest.raises(InputError, match="needs the training schedule"):
            ScheduleLookup(low, high, c["schedule_centroids"], w, lookup=name, k=1, eps=1e-6, n_candidates=8)


def test_dynamics_key_written_out(lookup_data):
    query = lookup_data[-1]
    key = dynamics_key(query)
    np.testing.assert_allclose(key[:, [0, 1, 8, 9, 10, 11]], _key(query), rtol=1e-14, atol=0)
    np.testing.assert_array_equal(key[:, 2:8], 0.0)  # velocities left out


@pytest.mark.parametrize("k", [1, 4])
def test_dynamics_lookup_is_the_nearest_samples_in_the_key(lookup_data, k):
    """Brute force in the written-out key: the k distinct clusters whose nearest training
    samples are nearest; velocities do not matter."""
    s, c, low, high, w, query = lookup_data
    labels, sched = c["labels"], s["schedule"]
    lk = ScheduleLookup(low, high, c["schedule_centroids"], w, lookup="dynamics", k=k, eps=1e-6,
                        samples_schedule=sched, labels=labels, n_candidates=16)  # fmt: skip
    kt, kq = _key(sched), _key(query)
    lo, hi = kt.min(axis=0), kt.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    ww = w[[0, 1, 8, 9, 10, 11]]
    D = np.linalg.norm(((kq - lo) / span * ww)[:, None] - ((kt - lo) / span * ww)[None], axis=2)
    K = len(c["counts"])
    Dc = np.stack([D[:, labels == j].min(axis=1) for j in range(K)], axis=1)
    nb = lk.query(query)
    np.testing.assert_array_equal(nb.clusters, np.argsort(Dc, axis=1)[:, :k])
    np.testing.assert_allclose(nb.distances, np.sort(Dc, axis=1)[:, :k], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(lk.nearest(query), labels[D.argmin(axis=1)])
    _check_weights(nb)
    moved = query.copy()
    moved[:, 2:8] = np.random.default_rng(3).uniform(-5, 5, size=(len(query), 6))
    np.testing.assert_array_equal(lk.query(moved).clusters, nb.clusters)
