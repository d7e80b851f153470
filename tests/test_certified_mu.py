"""Upper bounds on mu that are upper bounds over every frequency (issue 18, item 2).

Before: tune's mu, validate's dense beta and the blended-loop bound were values on a
frequency grid (refined around its peaks): lower estimates of the supremum, up to 0.14 %
below an exact evaluation on some states.  Here each reported bound is checked against an
independent, much denser and optimised evaluation on random loops.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from aerogs_cli.validation.coverage import blended_mu_upper
from aerogs_cli.robust import mu_two_block, pd_blocks, peak_mu
from aerogs_cli.core.config import TuneConfig
from aerogs_cli.robust.certified import axis_interval_bounds, certified_peak_mu
from aerogs_cli.robust.frequency import FrequencyGrid

T = 0.01
GRID = FrequencyGrid.of(TuneConfig())  # the default search grid


def _random_pd(rng, n, light=False):
    Kp = np.exp(rng.uniform(np.log(10), np.log(3000), (n, 6)))
    Kd = np.exp(rng.uniform(np.log(0.2) if light else 0.0, np.log(200), (n, 6)))
    return Kp, Kd


def _exact_sup_closed(Kp, Kd, gm, ga):
    """sup_w mu by a 20,001-point grid, then a bounded scalar maximisation around its best points."""
    w = np.geomspace(1e-3, 1e5, 20_001)
    a, b = pd_blocks(Kp, Kd, T, w)
    mu = mu_two_block(gm, ga, a, b)

    def f(lw):
        aa, bb = pd_blocks(Kp, Kd, T, np.exp([lw]))
        return -float(mu_two_block(gm, ga, aa, bb)[0])

    best = mu.max()
    for j in np.argsort(mu)[-5:]:
        lo, hi = np.log(w[max(j - 1, 0)]), np.log(w[min(j + 1, len(w) - 1)])
        best = max(best, -minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12}).fun)
    return best


def test_axis_bounds_cover_every_frequency_of_their_interval():
    rng = np.random.default_rng(0)
    Kp, Kd = _random_pd(rng, 50, light=True)
    for _ in range(20):
        lo = np.exp(rng.uniform(np.log(1e-2), np.log(1e3)))
        hi = lo * np.exp(rng.uniform(0.0, 1.0))
        w = np.linspace(lo, hi, 2001)
        a, b = pd_blocks(Kp, Kd, T, w)  # (50, nw, 6)
        ua, ub = axis_interval_bounds(Kp, Kd, T, lo, hi)
        assert np.all(ua >= (np.abs(a) ** 2).max(axis=1) * (1 - 1e-12))
        assert np.all(ub >= (np.abs(b) ** 2).max(axis=1) * (1 - 1e-12))
    # the ends: [0, w] and [w, inf)
    w = np.geomspace(1e3, 1e8, 2001)
    a, b = pd_blocks(Kp, Kd, T, w)
    ua, ub = axis_interval_bounds(Kp, Kd, T, 1e3, np.inf)
    assert np.all(ua >= (np.abs(a) ** 2).max(axis=1)) and np.all(ub >= (np.abs(b) ** 2).max(axis=1))
    ua, ub = axis_interval_bounds(Kp, Kd, T, 0.0, 0.5)
    a, b = pd_blocks(Kp, Kd, T, np.linspace(1e-9, 0.5, 501))
    assert np.all(ua >= (np.abs(a) ** 2).max(axis=1)) and np.all(ub >= (np.abs(b) ** 2).max(axis=1))


@pytest.mark.parametrize("light", [False, True], ids=["random", "lightly-damped"])
def test_certified_upper_bound_is_never_below_an_exact_evaluation(light):
    rng = np.random.default_rng(7 if light else 3)
    n = 6
    Kp, Kd = _random_pd(rng, n, light)
    gm, ga = rng.uniform(0.05, 0.9, n), rng.uniform(0.01, 2.0, n)
    cp = certified_peak_mu(Kp, Kd, T, gm, ga, rtol=1e-3)
    for i in range(n):
        exact = _exact_sup_closed(Kp[i], Kd[i], gm[i], ga[i])
        assert cp.lower[i] <= exact * (1 + 1e-9)
        assert cp.upper[i] >= exact, (i, cp.upper[i], exact)
        assert cp.upper[i] <= exact * (1 + 1e-3) * (1 + 1e-9)  # and it is tight


def test_a_grid_peak_can_miss_the_supremum_the_certified_bound_cannot():
    # a lightly damped axis whose resonance falls between the points of a coarse grid:
    # the grid value is well below the sup, the certified bound is above it
    Kp, Kd = np.array([[900.0]]), np.array([[0.5]])
    coarse = peak_mu(Kp, Kd, T, 0.3, 0.1, n_grid=20, n_res=0, n_peaks=0).mu_peak[0]
    cp = certified_peak_mu(Kp, Kd, T, 0.3, 0.1, n_grid=20, n_res=0, n_peaks=0)
    exact = _exact_sup_closed(Kp[0], Kd[0], 0.3, 0.1)
    assert coarse < 0.8 * exact
    assert exact <= cp.upper[0] <= exact * 1.001


def test_unstable_loops_have_an_infinite_bound():
    cp = certified_peak_mu(np.array([[-1.0] * 6]), np.ones((1, 6)), T, 0.5, 0.5)
    assert np.isinf(cp.upper[0])


def _exact_blended(Kp, Kd, gm, ga):
    """sup_w min_d sqrt(1 + 1/d^2) sigma([gm A; d ga B]) by optimisation over w and d."""

    def at(w):
        jw = 1j * w
        K = Kp + (jw / (1 + jw * T)) * Kd
        B = np.linalg.inv(K - w * w * np.eye(6))
        A = np.eye(6) + w * w * B

        def f(x):
            return np.sqrt(1 + np.exp(-2 * x)) * np.linalg.norm(np.vstack([gm * A, np.exp(x) * ga * B]), 2)

        xs = np.linspace(-12, 12, 97)
        v = [f(x) for x in xs]
        k = int(np.argmin(v))
        r = minimize_scalar(f, bounds=(xs[max(k - 1, 0)], xs[min(k + 1, 96)]), method="bounded", options={"xatol": 1e-10})
        return min(r.fun, min(v))

    w = np.geomspace(1e-2, 1e4, 2000)
    jw = 1j * w
    K = Kp + (jw / (1 + jw * T))[:, None, None] * Kd
    B = np.linalg.inv(K - (w**2)[:, None, None] * np.eye(6))
    A = np.eye(6) + (w**2)[:, None, None] * B
    crude = gm * np.linalg.norm(A, 2, axis=(1, 2)) + ga * np.linalg.norm(B, 2, axis=(1, 2))
    best = 0.0
    for j in np.argsort(crude)[-4:]:
        lo, hi = np.log(w[max(j - 1, 0)]), np.log(w[min(j + 1, len(w) - 1)])
        r = minimize_scalar(lambda lw: -at(np.exp(lw)), bounds=(lo, hi), method="bounded", options={"xatol": 1e-9})
        best = max(best, -r.fun)
    return best


def test_blended_upper_bound_is_never_below_an_exact_evaluation():
    rng = np.random.default_rng(5)
    n = 5
    Q, _ = np.linalg.qr(rng.normal(size=(n, 6, 6)))
    Kp = np.einsum("nij,nj,nkj->nik", Q, np.exp(rng.uniform(np.log(20), np.log(2000), (n, 6))), Q)
    Kd = np.einsum("nij,nj,nkj->nik", Q, np.exp(rng.uniform(np.log(2), np.log(60), (n, 6))), Q)
    Kp = Kp + 0.02 * np.abs(Kp).mean() * rng.normal(size=Kp.shape)  # blends are not symmetric
    gm, ga = rng.uniform(0.05, 0.4, n), rng.uniform(0.001, 0.3, n)
    up = blended_mu_upper(Kp, Kd, T, gm, ga, GRID)
    for i in range(n):
        exact = _exact_blended(Kp[i], Kd[i], gm[i], ga[i])
        assert exact <= up[i] <= exact * 1.06, (i, up[i], exact)
    # without bisection the coarse grid proves nothing between its points
    assert np.all(np.isinf(blended_mu_upper(Kp, Kd, T, gm, ga, GRID, max_rounds=0)) | (up <= blended_mu_upper(Kp, Kd, T, gm, ga, GRID, max_rounds=0)))


def test_blended_bound_of_diagonal_gains_covers_the_closed_form():
    rng = np.random.default_rng(11)
    Kp, Kd = _random_pd(rng, 6)
    gm, ga = rng.uniform(0.05, 0.5, 6), rng.uniform(0.01, 0.5, 6)
    up = blended_mu_upper(np.stack([np.diag(k) for k in Kp]), np.stack([np.diag(k) for k in Kd]), T, gm, ga, GRID)
    exact = np.array([_exact_sup_closed(Kp[i], Kd[i], gm[i], ga[i]) for i in range(6)])
    assert np.all(up >= exact) and np.all(up <= exact * 1.06)
