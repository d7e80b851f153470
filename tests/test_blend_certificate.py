"""The blended law's certificate over every weight vector (aerogs_cli.robust.blend).

Checked against independent computations on synthetic clusters: the q-space closed loop
of the law itself, with a true inertia and bias anywhere inside the top-1 cluster's
bounds and weights sampled densely over the capped simplex, never exceeds the proven bound;
the loop is stable for any inertia; the frequency bound covers a dense grid.
"""

from __future__ import annotations

import numpy as np
import pytest

from aerogs_cli.design.formulations.normalized import sqrtm_spd
from aerogs_cli.robust.blend import _f_lower, blend_caps, box_gain_bound, cap_weights, pair_spectra, symmetric_gains

T = 0.01
E_TOL = 0.1


def _spd(rng, n=6, cond=30.0):
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return Q @ np.diag(np.geomspace(1.0, cond, n) * rng.uniform(0.5, 2.0)) @ Q.T


def _clusters(seed, K=6):
    """K neighbouring clusters: nominal inertias near a common one, diagonal gains, biases."""
    rng = np.random.default_rng(seed)
    base = _spd(rng)
    M_hat = np.stack([base @ (np.eye(6) + 0.05 * (lambda A: A + A.T)(rng.normal(size=(6, 6)))) for _ in range(K)])
    M_hat = 0.5 * (M_hat + np.swapaxes(M_hat, 1, 2))
    Kp = rng.uniform(40.0, 400.0, size=(K, 6))
    Kd = 2.0 * 0.9 * np.sqrt(Kp) * rng.uniform(0.8, 1.2, size=(K, 6))
    R = sqrtm_spd(M_hat)
    Kp_q, Kd_q = R @ (Kp[:, :, None] * R), R @ (Kd[:, :, None] * R)
    N_hat = rng.normal(scale=0.05, size=(K, 6))
    return M_hat, Kp_q, Kd_q, N_hat, R


def _peak_gain(M, Kp_b, Kd_b, R_c, d, w):
    """max over the frequencies w of ||R_c (-w^2 M + Kp_b + s~ Kd_b)^-1 d|| (the law's own loop)."""
    s = 1j * w / (1.0 + 1j * w * T)
    Z = -(w**2)[:, None, None] * M + Kp_b + s[:, None, None] * Kd_b
    e = np.linalg.solve(Z, np.broadcast_to(d.astype(complex), (len(w), 6))[..., None])[..., 0]
    return np.linalg.norm(e @ R_c.T, axis=1).max()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_blend_bound_never_below_dense_sampling_of_weights(seed):
    M_hat, Kp_q, Kd_q, N_hat, R = _clusters(seed)
    K = len(M_hat)
    gm = np.full(K, 0.25)
    ga = np.full(K, 3.0)  # caps between 0 and 3/4: the bound binds
    sp = pair_spectra(M_hat, Kp_q, Kd_q, N_hat)
    caps = blend_caps(sp, gm, ga, T, E_TOL)
    assert caps.applicable and np.all(caps.ratio_alone < 1.0)
    assert np.all(caps.cap > 0) and np.all(caps.ratio[caps.cap > 0] < 1.0)
    rng = np.random.default_rng(100 + seed)
    w = np.geomspace(0.1, 2000.0, 1500)
    worst = 0.0
    for c in range(K):
        Rc = R[c]
        for _ in range(60):
            others = rng.choice([j for j in range(K) if j != c], size=3, replace=False)
            idx = np.r_[c, others]
            raw = np.sort(rng.dirichlet(np.full(4, rng.choice([0.2, 1.0, 5.0]))))[::-1]  # nearest largest
            wt = cap_weights(idx[None], raw[None], caps.cap)[0]
            assert wt[1:].sum() <= caps.cap[c] + 1e-12
            # a true inertia and bias anywhere inside c's bounds
            Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
            Minv_n = Q @ np.diag(rng.uniform(1 - gm[c], 1 + gm[c], 6)) @ Q.T  # R M^-1 R
            M = Rc @ np.linalg.inv(Minv_n) @ Rc
            u = rng.normal(size=6)
            N = N_hat[c] - M @ np.linalg.solve(Rc, u / np.linalg.norm(u) * ga[c])  # ||R M^-1 (N_hat - N)|| = ga
            Kp_b, Kd_b = np.einsum("k,kij->ij", wt, Kp_q[idx]), np.einsum("k,kij->ij", wt, Kd_q[idx])
            Nb = wt @ N_hat[idx]
            g = _peak_gain(M, Kp_b, Kd_b, Rc, N - Nb, w) / E_TOL
            assert g <= caps.ratio[c] * (1 + 1e-9), (c, g, caps.ratio[c])
            worst = max(worst, g / caps.ratio[c])
    assert worst > 0.05  # the sampled loops are not trivially far from the bound


def test_caps_shrink_when_the_neighbours_differ_more():
    M_hat, Kp_q, Kd_q, N_hat, _ = _clusters(3)
    K = len(M_hat)
    gm, ga = np.full(K, 0.25), np.full(K, 3.0)
    near = blend_caps(pair_spectra(M_hat, Kp_q, Kd_q, N_hat), gm, ga, T, E_TOL).cap
    far_Kp = Kp_q.copy()
    far_Kp[0] *= 0.2  # one much softer cluster: blending it in lowers every loop's stiffness bound
    far = blend_caps(pair_spectra(M_hat, far_Kp, Kd_q, N_hat), gm, ga, T, E_TOL).cap
    assert np.all(far[1:] <= near[1:]) and np.any(far[1:] < near[1:])


def test_blended_loop_is_stable_for_any_inertia_and_weights():
    """The passivity argument: any SPD M, any convex blend of SPD gains -> Hurwitz loop."""
    M_hat, Kp_q, Kd_q, _, _ = _clusters(4)
    rng = np.random.default_rng(7)
    n = 6
    for _ in range(300):
        M = _spd(rng, cond=rng.uniform(1, 3000))
        wt = rng.dirichlet(np.full(len(M_hat), 0.3))
        Kp_b, Kd_b = np.einsum("k,kij->ij", wt, Kp_q), np.einsum("k,kij->ij", wt, Kd_q)
        Mi = np.linalg.inv(M)
        # states [e, e_dot, f]: M e_dd = -Kp e - Kd f, T f_dot = e_dot - f
        A = np.block([[np.zeros((n, n)), np.eye(n), np.zeros((n, n))],
                      [-Mi @ Kp_b, np.zeros((n, n)), -Mi @ Kd_b],
                      [np.zeros((n, n)), np.eye(n) / T, -np.eye(n) / T]])  # fmt: skip
        assert np.linalg.eigvals(A).real.max() < 0


def test_box_gain_bound_covers_a_dense_grid_and_a_sharp_resonance():
    rng = np.random.default_rng(5)
    n = 40
    p_lo = rng.uniform(10, 500, n)
    p_hi = p_lo * rng.uniform(1, 5, n)
    k_lo = rng.uniform(0.05, 30, n)  # some very lightly damped
    k_hi = k_lo * rng.uniform(1, 3, n)
    h_lo = rng.uniform(0.5, 1.0, n)
    h_hi = h_lo * rng.uniform(1, 2, n)
    up, lo = box_gain_bound(p_lo, p_hi, k_lo, k_hi, h_lo, h_hi, T, n_grid=30)
    w = np.r_[0.0, np.geomspace(1e-3, 1e6, 20001)]
    f = _f_lower(w[None], w[None], *(x[:, None] for x in (p_lo, p_hi, k_lo, k_hi, h_lo, h_hi)), T)
    dense = (1.0 / f).max(axis=1)
    assert np.all(up >= dense * (1 - 1e-12))
    assert np.all(up <= lo * (1 + 1e-3) * (1 + 1e-9))
    # a box that admits a zero of f (no damping): no finite bound
    bad, _ = box_gain_bound(10.0, 20.0, 0.0, 1.0, 1.0, 1.0, T)
    assert np.isinf(bad).all()


def test_cap_weights():
    cl = np.array([[0, 1, 2, 3], [1, 0, 2, 3]])
    w = np.array([[0.4, 0.3, 0.2, 0.1], [0.9, 0.05, 0.03, 0.02]])
    out = cap_weights(cl, w, np.array([0.3, 0.5, 0.0, 0.0]))
    np.testing.assert_allclose(out.sum(axis=1), 1.0)
    np.testing.assert_allclose(out[0], [0.7, 0.15, 0.1, 0.05])  # capped at 0.3, order kept
    np.testing.assert_array_equal(out[1], w[1])  # 0.1 <= 0.5: unchanged
    np.testing.assert_array_equal(cap_weights(cl, w, None), w)


def test_non_symmetric_gains_get_no_blend():
    M_hat, Kp_q, Kd_q, N_hat, _ = _clusters(6)
    Kp_paper = M_hat @ np.broadcast_to(np.diag(np.arange(1.0, 7.0) * 50), M_hat.shape)  # paper formulation: M_hat Kp
    assert symmetric_gains(Kp_q, Kd_q) and not symmetric_gains(Kp_paper, Kd_q)
    c = blend_caps(None, np.full(6, 0.2), np.full(6, 0.01), T, E_TOL)
    assert not c.applicable and np.all(c.cap == 0)
