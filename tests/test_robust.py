"""Tests of the robust-analysis math: closed-form mu, general mu bounds, PD blocks."""

from __future__ import annotations

import time

import control
import numpy as np
import pytest

from aerogs_cli.core.errors import InputError
from aerogs_cli.robust import (
    interconnection,
    log_grid,
    mu2_two_block,
    mu_bounds,
    mu_sweep,
    mu_two_block,
    nominal_stable,
    pd_block_gains_sq,
    pd_blocks,
    peak_mu,
    resonance_frequencies,
)


def _cplx(rng, *shape):
    return rng.standard_normal(shape) + 1j * rng.standard_normal(shape)


def _random_loop(rng):
    Kp = rng.uniform(0.5, 400.0, 6)
    Kd = rng.uniform(0.05, 40.0, 6)
    T = rng.uniform(0.001, 0.05)
    return Kp, Kd, T


# --------------------------------------------------------------------------------------
# closed form
# --------------------------------------------------------------------------------------


def test_closed_form_matches_general_mu_on_interconnection():
    rng = np.random.default_rng(11)
    for _ in range(25):
        Kp, Kd, T = _random_loop(rng)
        gm = rng.uniform(0.02, 2.0)
        ga = rng.uniform(0.02, 2.0)
        w = 10.0 ** rng.uniform(-2, 3.5)
        a, b = pd_blocks(Kp, Kd, T, [w])
        mu, d = mu_two_block(gm, ga, a[0], b[0], return_d=True)
        M = interconnection(a[0], b[0], gm, ga)
        assert M.shape == (12, 12)
        r = mu_bounds(M, (6, 6))
        assert r.upper == pytest.approx(float(mu), rel=1e-6)
        assert r.lower == pytest.approx(float(mu), rel=1e-6)
        # input-side scaling G diag(gm I, ga I) has the same mu
        G = interconnection(a[0], b[0])
        S = np.diag(np.r_[np.full(6, gm), np.full(6, ga)])
        assert mu_bounds(G @ S, (6, 6)).upper == pytest.approx(float(mu), rel=1e-6)
        # the closed form's optimal d is an optimal D-scale of the general problem
        D = np.diag(np.r_[np.ones(6), np.full(6, float(d))])
        assert np.linalg.norm(D @ M @ np.linalg.inv(D), 2) == pytest.approx(float(mu), rel=1e-9)


def test_closed_form_single_axis_and_methods_agree():
    rng = np.random.default_rng(2)
    a = _cplx(rng, 50, 1)
    b = _cplx(rng, 50, 1)
    mu = mu_two_block(0.7, 1.3, a, b)
    assert np.allclose(mu, 0.7 * np.abs(a[:, 0]) + 1.3 * np.abs(b[:, 0]), rtol=1e-13)

    A = rng.lognormal(size=(4000, 6))
    B = rng.lognormal(size=(4000, 6))
    A[:300, 2] = 0.0
    B[300:600, 4] = 0.0
    A[600:700] = 0.0
    B[700:800] = 0.0
    A[800:900, :3] = 0.0
    B[800:900, 3:] = 0.0
    p = mu2_two_block(A, B, method="pairs")
    c = mu2_two_block(A, B, method="candidates")
    assert np.allclose(p, c, rtol=1e-12, atol=0)
    assert np.allclose(p[600:700], B[600:700].max(axis=1))  # A = 0: mu^2 = max B
    assert np.allclose(p[700:800], A[700:800].max(axis=1))  # B = 0: mu^2 = max A


def test_exact_d_minimisation_matches_brute_force_scan():
    rng = np.random.default_rng(5)
    n_case = 300
    A = rng.lognormal(sigma=2.0, size=(n_case, 6))
    B = rng.lognormal(sigma=2.0, size=(n_case, 6))
    A[:20, 1] = 0.0
    B[20:40, 3] = 0.0
    mu2, t_opt = mu2_two_block(A, B, return_t=True)

    def scan(t):
        return ((A[:, None, :] + B[:, None, :] * t[..., None]).max(axis=-1)
                * (1.0 + 1.0 / t))

    # 20,000 log points of d = sqrt(t) over 16 decades, then a zoom on the best one
    d = np.geomspace(1e-8, 1e8, 20_000)
    t = np.broadcast_to(d**2, (n_case, d.size))
    f = scan(t)
    j = np.argmin(f, axis=1)
    step = np.log(d[1] / d[0])
    dz = d[j][:, None] * np.exp(np.linspace(-2 * step, 2 * step, 20_000))[None, :]
    brute = np.minimum(f.min(axis=1), scan(dz**2).min(axis=1))

    assert np.all(mu2 <= brute * (1 + 1e-12))  # exact minimum is never above a sample
    assert np.max(brute / mu2 - 1) < 1e-6
    # the returned minimiser attains the value
    val = (A + B * t_opt[:, None]).max(axis=1) * (1 + 1 / t_opt)
    assert np.allclose(val, mu2, rtol=1e-12)


# --------------------------------------------------------------------------------------
# general structured singular value
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("structure", [(1, 1, 1), (2, 3), (6, 6), (1, 2, 3), (1, 1, 1, 1),
                                       (1, 2, 3, 1)])
def test_lower_below_upper_and_certificate(structure):
    rng = np.random.default_rng(sum(structure) * 7 + len(structure))
    n = sum(structure)
    for _ in range(6):
        M = _cplx(rng, n, n) * rng.lognormal(size=(n, 1))
        r = mu_bounds(M, structure)
        assert 0 < r.lower <= r.upper * (1 + 1e-12)
        D = np.diag(np.repeat(r.d, structure))
        assert r.upper == pytest.approx(np.linalg.norm(D @ M @ np.linalg.inv(D), 2), rel=1e-12)
        # destabilising perturbation: block diagonal, norm 1/lower, I - M Delta singular
        delta = r.delta
        assert np.linalg.norm(delta, 2) == pytest.approx(1.0 / r.lower, rel=1e-9)
        off = delta.copy()
        start = 0
        for s in structure:
            off[start:start + s, start:start + s] = 0.0
            start += s
        assert np.all(off == 0)
        smin = np.linalg.svd(np.eye(n) - M @ delta, compute_uv=False)[-1]
        assert smin < 1e-9
        assert abs(np.linalg.det(np.eye(n) - M @ delta)) < 1e-8
        if len(structure) <= 3:  # at most three full blocks (2S + F <= 3): mu = upper
            assert r.lower == pytest.approx(r.upper, rel=1e-6)


@pytest.mark.parametrize("method", ["power", "subspace"])
def test_each_lower_bound_method_reaches_mu_for_up_to_three_blocks(method):
    rng = np.random.default_rng(17)
    for structure in [(6, 6), (2, 3), (1, 2, 3), (1, 1, 1)]:
        n = sum(structure)
        for _ in range(4):
            M = _cplx(rng, n, n)
            r = mu_bounds(M, structure, lower=method)
            assert r.lower == pytest.approx(r.upper, rel=1e-6)
            smin = np.linalg.svd(np.eye(n) - M @ r.delta, compute_uv=False)[-1]
            assert smin < 1e-9


def test_subspace_lower_bound_at_line_crossings():
    # when the closed-form optimum is a crossing of two axes' lines, the top singular
    # value of the optimally scaled interconnection is repeated; the subspace
    # construction must still reach mu
    rng = np.random.default_rng(23)
    found = 0
    while found < 6:
        a = _cplx(rng, 6)
        b = _cplx(rng, 6)
        A, B = np.abs(a) ** 2, np.abs(b) ** 2
        mu2 = mu2_two_block(A, B)
        if mu2 <= np.max((np.sqrt(A) + np.sqrt(B)) ** 2) * (1 + 1e-6):
            continue  # an axis minimiser is optimal: no crossing
        found += 1
        M = interconnection(a, b)
        r = mu_bounds(M, (6, 6), lower="subspace")
        assert r.upper == pytest.approx(np.sqrt(mu2), rel=1e-6)
        assert r.lower == pytest.approx(np.sqrt(mu2), rel=1e-6)


def test_single_full_block_is_max_singular_value():
    rng = np.random.default_rng(3)
    for n in (1, 4, 9):
        M = _cplx(rng, n, n)
        r = mu_bounds(M, (n,))
        smax = np.linalg.norm(M, 2)
        assert r.upper == pytest.approx(smax, rel=1e-12)
        assert r.lower == pytest.approx(smax, rel=1e-10)


def test_rank_one_scalar_blocks_sum_of_products():
    rng = np.random.default_rng(4)
    for n in (2, 3, 5, 8):
        u = _cplx(rng, n)
        v = _cplx(rng, n)
        M = np.outer(u, v)
        expect = np.sum(np.abs(u * v))
        r = mu_bounds(M, (1,) * n)
        assert r.upper == pytest.approx(expect, rel=1e-6)
        assert r.lower == pytest.approx(expect, rel=1e-9)
        assert r.lower <= r.upper * (1 + 1e-12)


def test_structure_matters_block_triangular():
    # for a block upper-triangular M, mu over (2, 2) is the max of the diagonal blocks'
    # norms, far below sigma_max(M)
    rng = np.random.default_rng(8)
    M = _cplx(rng, 4, 4)
    M[2:, :2] = 0.0
    M[:2, 2:] *= 100.0
    r = mu_bounds(M, (2, 2))
    expect = max(np.linalg.norm(M[:2, :2], 2), np.linalg.norm(M[2:, 2:], 2))
    assert r.upper == pytest.approx(expect, rel=1e-6)
    assert r.lower == pytest.approx(expect, rel=1e-6)
    assert np.linalg.norm(M, 2) > 10 * expect


def test_mu_sweep_finds_critical_frequency():
    Kp = np.array([4.0, 9.0, 16.0, 25.0, 36.0, 49.0])
    Kd = np.array([0.4, 0.5, 0.6, 0.8, 1.0, 1.2])
    gm, ga = 0.3, 0.5
    w = np.geomspace(0.5, 20.0, 60)

    def G_of_w(wk):
        a, b = pd_blocks(Kp, Kd, 0.01, [wk])
        return interconnection(a[0], b[0], gm, ga)

    sw = mu_sweep(G_of_w, w, (6, 6))
    a, b = pd_blocks(Kp, Kd, 0.01, w)
    mu = mu_two_block(gm, ga, a, b)
    assert np.allclose(sw.upper, mu, rtol=1e-6)
    assert np.allclose(sw.lower, mu, rtol=1e-6)
    assert sw.w_crit == w[np.argmax(mu)]
    M = G_of_w(sw.w_crit)
    assert np.linalg.svd(np.eye(12) - M @ sw.delta_crit, compute_uv=False)[-1] < 1e-9
    # array input gives the same sweep
    sw2 = mu_sweep(np.array([G_of_w(x) for x in w]), w, (6, 6))
    assert np.allclose(sw2.lower, sw.lower, rtol=1e-9)


def test_mu_bounds_rejects_bad_input():
    with pytest.raises(InputError):
        mu_bounds(np.ones((3, 4)), (3,))
    with pytest.raises(InputError):
        mu_bounds(np.ones((3, 3)), (1, 1))
    with pytest.raises(InputError):
        mu_bounds(np.ones((3, 3)), (0, 3))
    with pytest.raises(InputError):
        mu_bounds(np.full((2, 2), np.nan), (1, 1))
    with pytest.raises(InputError):
        mu_bounds(np.eye(2), (1, 1), lower="newton")
    zero = mu_bounds(np.zeros((3, 3)), (1, 2))
    assert zero.upper == 0 and zero.lower == 0 and zero.delta is None


# --------------------------------------------------------------------------------------
# loops: blocks and nominal stability against python-control
# --------------------------------------------------------------------------------------


def test_blocks_match_python_control():
    rng = np.random.default_rng(21)
    s = control.tf("s")
    plant = 1 / s**2
    for _ in range(8):
        Kp, Kd, T = _random_loop(rng)
        w = 10.0 ** rng.uniform(-2, 4, 7)
        a, b = pd_blocks(Kp, Kd, T, w)
        a2, b2 = pd_block_gains_sq(Kp, Kd, T, w)
        assert a.shape == b.shape == (7, 6)
        for i in range(6):
            K = Kp[i] + Kd[i] * s / (T * s + 1)
            sys_a = control.feedback(plant * K, 1)
            sys_b = control.feedback(plant, K)
            ref_a = np.array([complex(sys_a(1j * x)) for x in w])
            ref_b = np.array([complex(sys_b(1j * x)) for x in w])
            assert np.allclose(a[:, i], ref_a, rtol=1e-8, atol=0)
            assert np.allclose(b[:, i], ref_b, rtol=1e-8, atol=0)
        assert np.allclose(a2, np.abs(a) ** 2, rtol=1e-12)
        assert np.allclose(b2, np.abs(b) ** 2, rtol=1e-12)


def test_blocks_batch_shapes():
    rng = np.random.default_rng(1)
    Kp = rng.uniform(1, 10, (3, 4, 6))
    Kd = rng.uniform(1, 10, (3, 4, 6))
    w = log_grid(0.1, 100.0, 9)
    a, b = pd_blocks(Kp, Kd, 0.01, w)
    assert a.shape == (3, 4, 9, 6)
    a1, _ = pd_blocks(Kp[2, 1], Kd[2, 1], 0.01, w)
    assert np.allclose(a[2, 1], a1)
    wb = np.broadcast_to(w, (3, 4, 9)) * 2.0  # per-element grids
    a3, _ = pd_blocks(Kp, Kd, 0.01, wb)
    a4, _ = pd_blocks(Kp[0, 3], Kd[0, 3], 0.01, w * 2.0)
    assert np.allclose(a3[0, 3], a4)
    with pytest.raises(InputError):
        pd_blocks(Kp, Kd, -0.01, w)
    with pytest.raises(InputError):
        pd_blocks(Kp, Kd, 0.01, np.ones((2, 9)))


def test_nominal_stability_matches_python_control_poles():
    rng = np.random.default_rng(31)
    s = control.tf("s")
    plant = 1 / s**2
    n_case = 60
    Kp = rng.uniform(-5.0, 50.0, (n_case, 6))
    Kd = rng.uniform(-3.0, 10.0, (n_case, 6))
    T = rng.uniform(0.001, 0.2, (n_case, 1))
    Kp[:10] = np.abs(Kp[:10])
    Kd[:10] = np.abs(Kd[:10])  # some all-stable rows
    per_axis = nominal_stable(Kp, Kd, T, per_axis=True)
    assert per_axis.shape == (n_case, 6)
    assert np.array_equal(nominal_stable(Kp, Kd, T), per_axis.all(axis=1))
    expect = np.empty_like(per_axis)
    for c in range(n_case):
        for i in range(6):
            K = Kp[c, i] + Kd[c, i] * s / (T[c, 0] * s + 1)
            poles = control.poles(control.feedback(plant * K, 1))
            assert poles.size == 3
            expect[c, i] = np.all(poles.real < 0)
    assert np.array_equal(per_axis, expect)
    assert per_axis.any() and not per_axis.all()
    assert nominal_stable(Kp[:10], Kd[:10], T[:10]).all()


# --------------------------------------------------------------------------------------
# peak over frequency
# --------------------------------------------------------------------------------------


def _brute_peak(Kp, Kd, T, gm, ga, n=200_000, w_min=1e-2, w_max=1e4):
    w = np.geomspace(w_min, w_max, n)
    a, b = pd_blocks(Kp, Kd, T, w)
    mu = mu_two_block(gm, ga, a, b)
    j = int(np.argmax(mu))
    return float(mu[j]), float(w[j]), float(np.abs(a).max())


def test_lightly_damped_peak_not_missed():
    # axis 0: lightly damped resonance at 20 rad/s (relative half-width ~0.24 %);
    # axes 1-5: soft loops whose b-block makes a broad low-frequency peak
    Kp = np.array([400.0, 0.05, 0.05, 0.05, 0.05, 0.05])
    Kd = np.array([0.1, 0.3, 0.3, 0.3, 0.3, 0.3])
    gm, ga = 0.015, 0.1
    ref, w_ref, _ = _brute_peak(Kp, Kd, 0.01, gm, ga)
    assert 19.0 < w_ref < 21.0

    naive = peak_mu(Kp, Kd, 0.01, gm, ga, n_grid=160, n_res=0, n_peaks=1)
    assert naive.mu_peak < 0.95 * ref  # coarse grid + refine-the-largest misses > 5 %
    assert naive.w_peak < 1.0  # ... because it polishes the low-frequency peak

    r = peak_mu(Kp, Kd, 0.01, gm, ga)
    assert abs(r.mu_peak / ref - 1) < 1e-3
    assert r.mu_peak >= ref * (1 - 1e-9)  # the refined peak is not below the dense grid
    assert abs(r.w_peak / w_ref - 1) < 1e-3
    assert r.beta == pytest.approx(1 / r.mu_peak)


def test_peak_mu_batch_against_dense_grid():
    rng = np.random.default_rng(41)
    Kp = rng.uniform(0.5, 300.0, (3, 4, 6))
    Kd = rng.uniform(0.05, 30.0, (3, 4, 6))
    gm = rng.uniform(0.1, 1.0, (3, 4))
    ga = rng.uniform(0.1, 1.0, (3, 4))
    Kd[1, 2, 3] = -0.5  # one unstable candidate
    r = peak_mu(Kp, Kd, 0.01, gm, ga)
    assert r.mu_peak.shape == r.beta.shape == r.beta_stab.shape == (3, 4)
    assert not r.stable[1, 2] and r.beta[1, 2] == 0 and r.beta_stab[1, 2] == 0
    for c in range(3):
        for k in range(4):
            if (c, k) == (1, 2):
                continue
            ref, _, a_ref = _brute_peak(Kp[c, k], Kd[c, k], 0.01, gm[c, k], ga[c, k],
                                        n=100_000)
            assert r.mu_peak[c, k] == pytest.approx(ref, rel=1e-4)
            assert r.mu_peak[c, k] >= ref * (1 - 1e-9)
            assert r.beta_stab[c, k] == pytest.approx(1 / (gm[c, k] * a_ref), rel=1e-4)
            # one row alone gives the same answer as inside the batch
            one = peak_mu(Kp[c, k], Kd[c, k], 0.01, gm[c, k], ga[c, k])
            assert one.mu_peak == pytest.approx(r.mu_peak[c, k], rel=1e-12)


def test_peak_mu_grid_maximum_is_exact():
    # without refinement the result is the exact maximum over the log grid
    rng = np.random.default_rng(43)
    Kp = rng.uniform(0.5, 300.0, (20, 6))
    Kd = rng.uniform(0.05, 30.0, (20, 6))
    gm = rng.uniform(0.1, 1.0, 20)
    ga = rng.uniform(0.1, 1.0, 20)
    # row 0: the grid maximum is at a crossing of two axes (mu > max_i of the
    # single-axis values gm |a_i| + ga |b_i| there)
    Kp[0] = [304.0, 0.59, 0.27, 0.40, 1.37, 2.07]
    Kd[0] = [19.6, 0.24, 29.5, 0.20, 10.7, 0.33]
    gm[0], ga[0] = 1.04, 0.18
    w = log_grid(1e-2, 1e4, 50)
    r = peak_mu(Kp, Kd, 0.01, gm, ga, n_grid=50, n_res=0, n_peaks=0)
    a, b = pd_blocks(Kp, Kd, 0.01, w)
    mu = mu_two_block(gm[:, None], ga[:, None], a, b)
    single = (gm[:, None, None] * np.abs(a) + ga[:, None, None] * np.abs(b)).max(axis=-1)
    assert mu[0].max() > 1.002 * single[0].max()
    assert np.allclose(r.mu_peak, mu.max(axis=1), rtol=1e-12)
    assert np.allclose(r.w_peak, w[np.argmax(mu, axis=1)])
    assert np.allclose(r.a_peak, np.abs(a).max(axis=(1, 2)), rtol=1e-12)


def test_frequency_grid_is_the_config_grid_and_its_options_are_peak_mu_s():
    from aerogs_cli.core.config import TuneConfig
    from aerogs_cli.robust import FrequencyGrid

    t = TuneConfig(w_min=0.05, w_max=500.0, n_grid=40, n_resonance=2, n_peaks=1)
    g = FrequencyGrid.of(t)
    assert (g.w_min, g.w_max, g.n_grid, g.n_res, g.n_peaks) == (0.05, 500.0, 40, 2, 1)
    w = g.points()
    assert w.shape == (40,) and w[0] == pytest.approx(0.05) and w[-1] == pytest.approx(500.0)
    assert np.allclose(np.diff(np.log(w)), np.log(500.0 / 0.05) / 39)  # log spaced
    d = g.denser(3)
    assert (d.n_grid, d.n_res, d.w_min, d.w_max) == (120, 6, 0.05, 500.0)
    assert FrequencyGrid.of(TuneConfig(n_resonance=0)).denser(2).n_res == 2  # one per axis at least
    # the options are exactly peak_mu's grid keywords: the same peak either way
    rng = np.random.default_rng(2)
    Kp, Kd = rng.uniform(5.0, 300.0, (4, 6)), rng.uniform(1.0, 30.0, (4, 6))
    a = peak_mu(Kp, Kd, 0.01, 0.4, 0.2, **g.options())
    b = peak_mu(Kp, Kd, 0.01, 0.4, 0.2, w_min=0.05, w_max=500.0, n_grid=40, n_res=2, n_peaks=1)
    assert np.array_equal(a.mu_peak, b.mu_peak)


@pytest.mark.parametrize("bad", [dict(w_min=0.0), dict(w_min=10.0, w_max=1.0), dict(w_max=float("inf")),
                                 dict(n_grid=1), dict(n_grid=2.5), dict(n_res=-1), dict(n_peaks=0.5)])
def test_frequency_grid_refuses_bad_ends_and_counts(bad):
    from aerogs_cli.robust import FrequencyGrid

    with pytest.raises(InputError):
        FrequencyGrid(**{**dict(w_min=1e-2, w_max=1e4, n_grid=80, n_res=5, n_peaks=3), **bad})


def test_peak_mu_throughput_is_vectorised():
    rng = np.random.default_rng(0)
    Kp = rng.uniform(1.0, 100.0, (300, 40, 6))
    Kd = rng.uniform(0.5, 20.0, (300, 40, 6))
    t0 = time.perf_counter()
    r = peak_mu(Kp, Kd, 0.01, 0.8, 0.5)
    dt = time.perf_counter() - t0
    assert r.beta.shape == (300, 40)
    assert np.all(np.isfinite(r.beta)) and np.all(r.beta > 0)
    assert dt < 10.0  # ~0.3 s measured; a per-candidate Python loop takes minutes


def test_resonance_frequency_is_where_real_part_vanishes():
    rng = np.random.default_rng(6)
    Kp = rng.uniform(1.0, 1e4, 50)
    Kd = rng.uniform(0.01, 500.0, 50)
    T = rng.uniform(0.0, 0.05, 50)
    w0, zeta = resonance_frequencies(Kp, Kd, T)
    re_k = Kp + Kd * T * w0**2 / (1 + w0**2 * T**2)
    assert np.allclose(re_k, w0**2, rtol=1e-9)
    assert np.all(zeta > 0)


def test_closed_form_refuses_negative_scales():
    with pytest.raises(InputError):
        peak_mu([1.0] * 6, [1.0] * 6, 0.01, -1.0, 1.0)
    with pytest.raises(InputError):
        mu2_two_block(np.ones((2, 6)), -np.ones((2, 6)))


# --------------------------------------------------------------------------------------
# the C evaluator of the closed-form mu: the same bits as the numpy reference
# --------------------------------------------------------------------------------------


def _peaks_equal(a, b) -> None:
    for f in ("mu_peak", "w_peak", "beta", "a_peak", "w_a_peak", "beta_stab", "stable"):
        x, y = getattr(a, f), getattr(b, f)
        assert np.array_equal(x, y, equal_nan=True), f
    assert a.n_eval == b.n_eval


@pytest.mark.parametrize("n_axes", [1, 2, 6])
@pytest.mark.parametrize("stability", [True, False])
def test_c_mu_kernel_gives_the_numpy_bits(n_axes, stability):
    from aerogs_cli.robust._ckernel import mu_kernel

    if mu_kernel("c") is None:
        pytest.skip("no C compiler: the numpy path is the only one")
    rng = np.random.default_rng(7 + n_axes)
    shape = (30, 12, n_axes)
    Kp = np.exp(rng.uniform(np.log(1e-3), np.log(1e5), shape))
    Kd = np.exp(rng.uniform(np.log(1e-3), np.log(1e3), shape))
    Kp[0, 0] = -1.0  # a nominally unstable row: not analysed
    Kd[1, :, 0] = Kd[1, :, -1]  # equal axes (ties of the pairwise reduction)
    Kp[1, :, 0] = Kp[1, :, -1]
    gm = rng.uniform(0.0, 1.5, (30, 1))
    ga = rng.uniform(0.0, 80.0, (30, 1))
    gm[2], ga[3] = 0.0, 0.0  # one block absent: the limits of the d-minimisation
    for T in (0.01, 0.0):
        c = peak_mu(Kp, Kd, T, gm, ga, kernel="c", stability=stability)
        ref = peak_mu(Kp, Kd, T, gm, ga, kernel="numpy", stability=stability)
        _peaks_equal(c, ref)
        assert np.all(np.isnan(c.beta_stab)) != stability


def test_c_mu_kernel_at_exact_poles_and_on_dense_grids():
    """Frequencies where |b| is infinite (w^2 = Kp with no damping) and a dense grid."""
    from aerogs_cli.robust._ckernel import mu_kernel

    if mu_kernel("c") is None:
        pytest.skip("no C compiler: the numpy path is the only one")
    Kp = np.array([[4.0, 9.0, 100.0], [1.0, 1.0, 1.0]])
    Kd = np.array([[1e-300, 2.0, 0.5], [0.3, 0.3, 0.3]])
    for kw in (dict(n_grid=7, w_min=2.0, w_max=2.0 + 1e-9), dict(n_grid=2000)):
        _peaks_equal(peak_mu(Kp, Kd, 0.0, 0.9, 3.0, kernel="c", **kw),
                     peak_mu(Kp, Kd, 0.0, 0.9, 3.0, kernel="numpy", **kw))  # fmt: skip
    with pytest.raises(InputError, match="mu kernel"):
        peak_mu(Kp, Kd, kernel="fortran")
