"""Tests of the per-cluster PD tuning: exact step metrics, the problem, the GA, tune().

Independent references used here:

* python-control: the per-axis loop (plant 1/s^2, PD with the derivative on the
  velocity filtered by 1/(T s + 1)) is built by feedback interconnection of transfer
  functions; the step error and the virtual input are impulse responses of E(s) and V(s),
  integrated by the trapezoid rule on a fine grid.
* scipy.integrate.solve_ivp on the state-space loop (x, x_dot, f) with the two cost
  integrals appended as states.
* aerogs_cli.robust.ssv.mu_bounds (general D-scaled mu upper bound) on a dense
  frequency grid for the reported beta of gains.h5.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from aerogs_cli.artifacts import FILENAMES, read_artifact
from aerogs_cli.core.config import TuneConfig
from aerogs_cli.robust import mu_bounds
from aerogs_cli.design.tuning import (
    BatchGA,
    MaxGenerations,
    TuningProblem,
    closed_loop_poles,
    final_choice,
    final_evaluation,
    make_problem,
    step_metrics,
    tune,
)

from .helpers import quick_pipeline_folder

T_DEFAULT = 0.01
H_DEFAULT = 2.0


# --------------------------------------------------------------------------------------
# the quick pipeline, run once per session (shared with test_simulation.py through a
# fixed folder under the session's base temp dir)
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def tune_arts(tmp_path_factory):
    """The stage-by-stage certified pipeline (sample .. simulate) and its design artifacts
    (not conftest's ``pipeline``, which is one ``aerogs run``)."""
    folder = quick_pipeline_folder(tmp_path_factory)
    arts = {st: read_artifact(folder / FILENAMES[st], st) for st in ("sample", "cluster", "bound", "tune")}
    return folder, arts


@pytest.fixture(scope="module")
def quick_problem(tune_arts, cert_cfg):
    """The tuning problem of the quick pipeline's clusters (W recomputed by hand)."""
    _, arts = tune_arts
    c, b = arts["cluster"], arts["bound"]
    M_hat = c["M_hat"] * b["nominal_scale"][:, None, None]
    assert str(b.attrs["formulation"]) == "normalized" == cert_cfg.bound.formulation
    W = M_hat  # tau = R v with R = M_hat^(1/2): tau^T tau = v^T M_hat v
    return make_problem(cert_cfg.tune, b["gamma_m"], b["gamma_a"], W)


def _small(cfg: TuneConfig, **kw) -> TuneConfig:
    base = dict(generations=4)
    base.update(kw)
    return cfg.model_copy(update=base)


# --------------------------------------------------------------------------------------
# references for the step metrics
# --------------------------------------------------------------------------------------


def _axis_tfs(Kp: float, Kd: float, T: float):
    """E(s) and V(s) (Laplace transforms of the unit-step error and virtual input).

    Built by interconnection: x = P v, v = Kp (r - x) - Kd f, f = s/(T s + 1) x.
    """
    s = control.tf("s")
    P = 1 / s**2
    sF = s / (T * s + 1)
    inner = control.feedback(P, Kd * sF)  # x / (Kp e)
    S_er = control.feedback(1, Kp * inner)  # e / r
    S_xr = control.feedback(Kp * inner, 1)  # x / r
    num, den = S_er.num[0][0], S_er.den[0][0]
    assert num[-1] == 0.0  # e/r has an exact zero at s = 0 (type-2 loop)
    E = control.tf(num[:-1], den)  # (e/r) / s
    V = s * S_xr  # v = x'' and x(0) = x'(0) = 0: V = s^2 X = s (x/r)
    assert len(E.den[0][0]) == 4 and len(V.den[0][0]) == 4
    return E, V


def _responses(Kp, Kd, T, H, n=20001):
    t = np.linspace(0.0, H, n)
    es, vs = [], []
    for kp, kd in zip(np.atleast_1d(Kp), np.atleast_1d(Kd)):
        E, V = _axis_tfs(float(kp), float(kd), T)
        es.append(control.impulse_response(E, t).outputs)
        vs.append(control.impulse_response(V, t).outputs)
    return t, np.array(es), np.array(vs)


def _metrics_from(t, e, v, W=None):
    H = t[-1] - t[0]
    rmse = np.sqrt(np.trapezoid(e**2, t, axis=1).mean() / H)
    W = np.eye(len(v)) if W is None else W
    effort = np.trapezoid(np.einsum("it,ij,jt->t", v, W, v), t) / H
    return rmse, effort


def _uniform_reference(kp, kd, T=T_DEFAULT, H=H_DEFAULT):
    """Reference metrics of six identical axes (W = I) from one axis."""
    t, e, v = _responses([kp], [kd], T, H)
    rmse, eff1 = _metrics_from(t, e, v)
    return rmse, 6.0 * eff1


def _random_gains(rng, n=6):
    cfg = TuneConfig()
    Kp = np.exp(rng.uniform(*np.log(cfg.kp_bounds), n))
    Kd = np.exp(rng.uniform(*np.log(cfg.kd_bounds), n))
    return Kp, Kd


def _random_spd(rng, n=6):
    A = rng.standard_normal((n, n))
    return A @ A.T + 0.1 * np.eye(n)


def _double_root_gains(p, T=T_DEFAULT):
    """Gains giving D(s) = T s^3 + s^2 + (Kp T + Kd) s + Kp a double root at s = p."""
    Kp = 2.0 * T * p**3 + p**2  # D(p) = 0 with D'(p) = 0
    Kd = -3.0 * T * p**2 - 2.0 * p - Kp * T  # D'(p) = 0
    return Kp, Kd


# --------------------------------------------------------------------------------------
# step metrics
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 2])
def test_step_metrics_agree_with_python_control(seed):
    rng = np.random.default_rng(seed)
    Kp, Kd = _random_gains(rng)
    W = _random_spd(rng)
    t, e, v = _responses(Kp, Kd, T_DEFAULT, H_DEFAULT)
    rmse_ref, eff_ref = _metrics_from(t, e, v, W)
    rmse, eff = step_metrics(Kp, Kd, T_DEFAULT, H_DEFAULT, W)
    assert float(rmse) == pytest.approx(rmse_ref, rel=1e-6)
    assert float(eff) == pytest.approx(eff_ref, rel=1e-6)
    # unweighted effort (W omitted = identity)
    _, eff_i_ref = _metrics_from(t, e, v)
    assert float(step_metrics(Kp, Kd, T_DEFAULT, H_DEFAULT)[1]) == pytest.approx(eff_i_ref, rel=1e-6)
    # batch shapes: (k, p, 6) gains with (k, 1, 6, 6) weights give the same numbers
    Kp_b = np.broadcast_to(Kp, (2, 3, 6))
    Kd_b = np.broadcast_to(Kd, (2, 3, 6))
    W_b = np.broadcast_to(W, (2, 1, 6, 6))
    rb, eb = step_metrics(Kp_b, Kd_b, T_DEFAULT, H_DEFAULT, W_b)
    assert rb.shape == eb.shape == (2, 3)
    np.testing.assert_allclose(rb, float(rmse), rtol=1e-13)
    np.testing.assert_allclose(eb, float(eff), rtol=1e-13)


def test_step_metrics_agree_with_state_space_simulation():
    rng = np.random.default_rng(7)
    Kp, Kd = _random_gains(rng)
    W = _random_spd(rng)
    T, H = 0.02, 1.5

    def rhs(_, y):
        x, xd, f = y[:6], y[6:12], y[12:18]
        v = Kp * (1.0 - x) - Kd * f
        e = 1.0 - x
        return np.concatenate([xd, v, (xd - f) / T, [e @ e, v @ W @ v]])

    sol = solve_ivp(rhs, (0.0, H), np.zeros(20), method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success
    ise, ieff = sol.y[18, -1], sol.y[19, -1]
    rmse, eff = step_metrics(Kp, Kd, T, H, W)
    assert float(rmse) == pytest.approx(np.sqrt(ise / 6.0 / H), rel=1e-6)
    assert float(eff) == pytest.approx(ieff / H, rel=1e-6)


def test_closed_loop_poles_equal_python_control_poles():
    rng = np.random.default_rng(3)
    Kp, Kd = _random_gains(rng)
    for T in (0.005, 0.01, 0.05):
        p = closed_loop_poles(Kp, Kd, T)
        assert p.shape == (6, 3)
        for i in range(6):
            s = control.tf("s")
            loop = control.feedback(Kp[i] * control.feedback(1 / s**2, Kd[i] * s / (T * s + 1)), 1)
            ref = np.sort_complex(control.poles(loop))
            got = np.sort_complex(p[i])
            np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
            assert np.all(got.real < 0)


@pytest.mark.parametrize("p", [-20.0, -10.0])
def test_step_metrics_double_root_is_finite_and_continuous(p):
    Kp, Kd = _double_root_gains(p)
    assert 10.0 <= Kp <= 3000.0 and 1.0 <= Kd <= 200.0
    poles = closed_loop_poles(Kp, Kd, T_DEFAULT)
    assert np.sort(np.abs(poles - p))[1] < 1e-5 * abs(p)  # really a double root at p
    kp6, kd6 = np.full(6, Kp), np.full(6, Kd)
    rmse, eff = step_metrics(kp6, kd6, T_DEFAULT, H_DEFAULT)
    assert np.isfinite(rmse) and np.isfinite(eff) and rmse > 0 and eff > 0
    for rel in (1e-9, 1e-7, 1e-5, -1e-9, -1e-7, -1e-5):
        r2, e2 = step_metrics(kp6, kd6 * (1.0 + rel), T_DEFAULT, H_DEFAULT)
        assert float(r2) == pytest.approx(float(rmse), rel=1e-4)
        assert float(e2) == pytest.approx(float(eff), rel=1e-4)
    # and against the independent reference
    rmse_ref, eff_ref = _uniform_reference(Kp, Kd)
    assert float(rmse) == pytest.approx(rmse_ref, rel=1e-4)
    assert float(eff) == pytest.approx(eff_ref, rel=1e-4)
    # a double root on one axis only, in a batch with ordinary axes
    rng = np.random.default_rng(5)
    Kp_m, Kd_m = _random_gains(rng)
    Kp_m[2], Kd_m[2] = Kp, Kd
    r_m, e_m = step_metrics(Kp_m, Kd_m, T_DEFAULT, H_DEFAULT)
    Kd_n = Kd_m.copy()
    Kd_n[2] *= 1.0 + 1e-7
    r_n, e_n = step_metrics(Kp_m, Kd_n, T_DEFAULT, H_DEFAULT)
    assert np.isfinite(r_m) and np.isfinite(e_m)
    assert float(r_m) == pytest.approx(float(r_n), rel=1e-4)
    assert float(e_m) == pytest.approx(float(e_n), rel=1e-4)


def test_step_metrics_triple_root():
    T = T_DEFAULT
    Kp, Kd = 1.0 / (27.0 * T * T), 8.0 / (27.0 * T)  # D(s) = T (s + 1/(3T))^3
    rmse, eff = step_metrics(np.full(6, Kp), np.full(6, Kd), T, H_DEFAULT)
    rmse_ref, eff_ref = _uniform_reference(Kp, Kd, T)
    assert float(rmse) == pytest.approx(rmse_ref, rel=1e-4)
    assert float(eff) == pytest.approx(eff_ref, rel=1e-4)


def test_step_metrics_nearly_double_root_just_above_nudge_threshold():
    Kp, Kd = _double_root_gains(-20.0)
    Kd = Kd * (1.0 + 1e-12)
    rmse, eff = step_metrics(np.full(6, Kp), np.full(6, Kd), T_DEFAULT, H_DEFAULT)
    rmse_ref, eff_ref = _uniform_reference(Kp, Kd)
    assert float(rmse) == pytest.approx(rmse_ref, rel=1e-4)
    assert float(eff) == pytest.approx(eff_ref, rel=1e-4)


# --------------------------------------------------------------------------------------
# the tuning problem
# --------------------------------------------------------------------------------------


def _mu_peak_dense(Kp, Kd, T, gm, ga, n=1500):
    """Peak over a dense log grid of the D-scaled bound of the two-block loop (independent
    of the closed form and of its frequency refinement), refined around the maximum."""
    w = np.geomspace(1e-2, 1e4, n)
    for _ in range(2):
        a, b = _blocks(Kp, Kd, T, w)
        mu = _screen(a, b, gm, ga)
        i = int(np.argmax(mu))
        w = np.linspace(w[max(i - 1, 0)], w[min(i + 1, len(w) - 1)], 101)
    a, b = _blocks(Kp, Kd, T, w)
    return float(_screen(a, b, gm, ga).max())


def test_evaluate_J_agrees_with_an_independent_computation(quick_problem, cert_cfg):
    """J of a few candidates from step responses of python-control transfer functions and
    a dense-grid D-scaled mu, not from the library's step metrics or closed form."""
    prob = quick_problem
    t = cert_cfg.tune
    rng = np.random.default_rng(0)
    K = prob.n_clusters
    X = prob.xl + rng.uniform(size=(K, 3, 12)) * (prob.xu - prob.xl)
    ev = prob.evaluate(X)
    assert ev.J.shape == (K, 3) and np.all(np.isfinite(ev.J))
    wn = t.reference_wn
    seen_violation = False
    for k in (K - 1,):
        W = prob.W[k]
        tr, er, vr = _responses(np.full(6, wn * wn), np.full(6, 2 * wn), t.T, t.horizon)
        rmse_ref, effort_ref = _metrics_from(tr, er, vr, W)
        for j in range(X.shape[1]):
            Kp, Kd = np.exp(X[k, j, :6]), np.exp(X[k, j, 6:])
            ts, e, v = _responses(Kp, Kd, t.T, t.horizon)
            rmse, effort_raw = _metrics_from(ts, e, v, W)
            mu = _mu_peak_dense(Kp, Kd, t.T, prob.gamma_m[k], prob.gamma_a[k] / t.e_tol)
            violation = max(0.0, mu - (1.0 - t.search_margin) / t.beta_min)
            seen_violation |= violation > 0
            J = t.a1 * rmse / rmse_ref + t.a2 * effort_raw / effort_ref + t.a3 * violation
            assert ev.rmse[k, j] == pytest.approx(rmse, rel=1e-5)
            assert ev.effort_raw[k, j] == pytest.approx(effort_raw, rel=1e-5)
            assert ev.mu[k, j] == pytest.approx(mu, rel=2e-3)
            assert ev.J[k, j] == pytest.approx(J, rel=2e-3)
    assert seen_violation  # the constraint term is exercised


def test_problem_is_frozen_and_changed_by_replace(quick_problem):
    import dataclasses

    from aerogs_cli.design.tuning import FINAL_GRID, final_evaluation

    prob = quick_problem
    grid, margin = prob.grid, prob.margin
    with pytest.raises(dataclasses.FrozenInstanceError):
        prob.margin = 0.5
    sub = prob.subset(np.array([2, 0]))
    assert sub is not prob and sub.n_clusters == 2 and prob.n_clusters > 2
    np.testing.assert_array_equal(sub.gamma_m, prob.gamma_m[[2, 0]])
    np.testing.assert_array_equal(sub.rmse_ref, prob.rmse_ref[[2, 0]])
    assert sub.grid == prob.grid
    fine = prob.with_grid(prob.grid.with_(**FINAL_GRID), margin=0.0)
    assert fine.grid.n_grid == FINAL_GRID["n_grid"] and fine.grid.w_max == prob.grid.w_max and fine.margin == 0.0
    X = np.broadcast_to((prob.xl + prob.xu) / 2, (prob.n_clusters, 12)).copy()
    final_evaluation(prob, X)
    assert prob.grid == grid and prob.margin == margin  # the dense re-evaluation leaves it alone


def test_reference_design_has_unit_rmse_and_effort(quick_problem, cert_cfg):
    prob = quick_problem
    wn = cert_cfg.tune.reference_wn
    K = prob.n_clusters
    x = np.r_[[np.log(wn * wn)] * 6, [np.log(2.0 * wn)] * 6]
    ev = prob.evaluate(np.broadcast_to(x, (K, 1, 12)).copy())
    np.testing.assert_allclose(ev.rmse[:, 0] / prob.rmse_ref, 1.0, rtol=1e-12)
    np.testing.assert_allclose(ev.effort[:, 0], 1.0, rtol=1e-12)
    # the references are the step metrics of that design on every cluster's W
    for k in range(K):
        r, e = step_metrics(np.full(6, wn * wn), np.full(6, 2 * wn), prob.T, prob.horizon, prob.W[k])
        assert prob.rmse_ref[k] == pytest.approx(float(r), rel=1e-13)
        assert prob.effort_ref[k] == pytest.approx(float(e), rel=1e-13)


# --------------------------------------------------------------------------------------
# the GA
# --------------------------------------------------------------------------------------


def _ga(t: TuneConfig) -> BatchGA:
    return BatchGA(t.population, t.elite, t.crossover_prob, t.mutation_prob, t.mutation_sigma)


def test_ga_batch_independence_and_determinism(quick_problem, cert_cfg):
    prob = quick_problem
    t = _small(cert_cfg.tune, generations=5)
    ga = _ga(t)
    K = prob.n_clusters
    seeds = t.seed + np.arange(K)
    res = ga.run(prob, seeds, MaxGenerations(t.generations))
    assert res.X.shape == (K, 12) and res.history.shape == (t.generations + 1, K)
    # every cluster alone, with its own seed
    for k in range(K):
        alone = ga.run(prob.subset(np.array([k])), np.array([seeds[k]]), MaxGenerations(t.generations))
        assert np.array_equal(alone.X[0], res.X[k]), k
        assert np.array_equal(alone.history[:, 0], res.history[:, k]), k
    # another order and a sub-batch
    perm = np.random.default_rng(1).permutation(K)[: max(3, K // 2)]
    part = ga.run(prob.subset(perm), seeds[perm], MaxGenerations(t.generations))
    assert np.array_equal(part.X, res.X[perm])
    # the same run twice
    again = ga.run(prob, seeds, MaxGenerations(t.generations))
    assert np.array_equal(again.X, res.X) and np.array_equal(again.population, res.population)


def test_ga_improves_and_history_is_monotone(quick_problem, cert_cfg):
    prob = quick_problem
    t = _small(cert_cfg.tune, generations=6)
    ga = _ga(t)
    seeds = t.seed + np.arange(prob.n_clusters)
    # initial population, recomputed with the same per-cluster streams
    X0 = ga.initial(prob, [np.random.default_rng(int(s)) for s in seeds])
    J0 = prob.evaluate(X0).J.min(axis=1)
    res = ga.run(prob, seeds, MaxGenerations(t.generations))
    np.testing.assert_array_equal(res.history[0], J0)
    assert np.all(res.best.J <= J0)
    assert np.all(np.diff(res.history, axis=0) <= 0.0)
    np.testing.assert_array_equal(res.best.J, res.history[-1])
    # the reported best is the evaluation of the reported genes
    np.testing.assert_allclose(prob.evaluate(res.X[:, None]).J[:, 0], res.best.J, rtol=1e-13)
    assert np.all(res.X >= prob.xl) and np.all(res.X <= prob.xu)


@pytest.mark.slow
def test_tune_does_not_depend_on_jobs_or_chunks(quick_problem, cert_cfg):
    prob = quick_problem
    t = _small(cert_cfg.tune, generations=5)
    a = tune(t.model_copy(update=dict(n_jobs=1, chunk=2)), prob)
    b = tune(t.model_copy(update=dict(n_jobs=2, chunk=5)), prob)
    assert np.array_equal(a.Kp, b.Kp)
    assert np.array_equal(a.Kd, b.Kd)
    assert np.array_equal(a.history, b.history)
    assert np.array_equal(a.final.J, b.final.J)
    assert a.resumed_chunks == b.resumed_chunks == 0


def test_work_items_split_only_the_chunks_left_over_for_the_last_round():
    from aerogs_cli.design.tuning import _work_items

    chunks = [np.arange(i, min(i + 50, 350)) for i in range(0, 350, 50)]
    items = _work_items(chunks, list(range(7)), 2)
    assert [i for i, _ in items] == [0, 1, 2, 3, 4, 5, 6, 6]  # 3.5 chunks per worker
    assert np.array_equal(np.concatenate([c for _, c in items]), np.arange(350))
    assert [len(c) for _, c in items][-2:] == [25, 25]
    assert [i for i, _ in _work_items(chunks, list(range(6)), 2)] == list(range(6))
    assert [i for i, _ in _work_items(chunks, list(range(7)), 1)] == list(range(7))
    small = [np.arange(0, 5), np.arange(5, 10)]  # pieces below MIN_ITEM clusters: not split
    assert [i for i, _ in _work_items(small, [0], 2)] == [0]


def test_split_chunks_and_the_search_without_stability_give_the_same_result(quick_problem, cert_cfg, monkeypatch):
    """Chunks split over the workers (a forced MIN_ITEM of 1) give the unsplit result, and the
    stability margins, computed for the chosen gains only, equal a full evaluation's."""
    import aerogs_cli.design.tuning as tuning

    prob = quick_problem
    t = _small(cert_cfg.tune, generations=3)
    a = tune(t.model_copy(update=dict(n_jobs=1, chunk=5)), prob)
    monkeypatch.setattr(tuning, "MIN_ITEM", 1)
    assert len(tuning._work_items([np.arange(5), np.arange(5, 10), np.arange(10, 12)], [0, 1, 2], 2)) == 4
    b = tune(t.model_copy(update=dict(n_jobs=2, chunk=5)), prob)
    assert _same(a, b)
    for f in a.final.__dataclass_fields__:
        assert np.array_equal(getattr(a.final, f), getattr(b.final, f)), f
    res = _ga(t).run(prob, t.seed + np.arange(prob.n_clusters), MaxGenerations(t.generations))
    X, chosen = final_choice(prob, res.population)
    assert np.array_equal(np.exp(X[:, :6]), a.Kp)
    full = final_evaluation(prob, X)  # every objective, the stability margin included
    for f in full.__dataclass_fields__:
        assert np.array_equal(getattr(full, f), getattr(chosen, f)), f
    best = prob.evaluate(res.X[:, None]).take(np.zeros(prob.n_clusters, dtype=int))
    assert np.array_equal(best.beta_stability, res.best.beta_stability)
    assert np.all(np.isnan(prob.evaluate(res.X[:, None], stability=False).beta_stability))


# --------------------------------------------------------------------------------------
# checkpoints
# --------------------------------------------------------------------------------------

KEY_A = "a3f1" * 16
KEY_B = "b7c2" * 16


def _chunk_files(root: Path, key: str) -> list[Path]:
    from aerogs_cli.design.tuning.checkpoint import Checkpoints

    return sorted(Checkpoints(root, key).folder.glob("chunk-*.npz"))


def _same(r1, r2) -> bool:
    return (
        np.array_equal(r1.Kp, r2.Kp)
        and np.array_equal(r1.Kd, r2.Kd)
        and np.array_equal(r1.history, r2.history)
        and np.array_equal(r1.final.J, r2.final.J)
    )


@pytest.fixture(scope="module")
def ckpt_setup(quick_problem, cert_cfg):
    t = _small(cert_cfg.tune, generations=3, chunk=5, n_jobs=1)
    plain = tune(t, quick_problem)
    n_chunks = -(-quick_problem.n_clusters // t.chunk)
    return t, plain, n_chunks


def test_checkpoint_resume_after_deleting_a_chunk(ckpt_setup, quick_problem, tmp_path):
    t, plain, n_chunks = ckpt_setup
    first = tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    assert first.resumed_chunks == 0 and _same(first, plain)
    files = _chunk_files(tmp_path, KEY_A)
    assert len(files) == n_chunks >= 2
    files[1].unlink()
    second = tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    assert second.resumed_chunks == n_chunks - 1
    assert _same(second, plain)
    assert len(_chunk_files(tmp_path, KEY_A)) == n_chunks  # the missing chunk was written again
    third = tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    assert third.resumed_chunks == n_chunks and _same(third, plain)


def test_checkpoint_of_another_key_is_not_used(ckpt_setup, quick_problem, tmp_path):
    t, plain, n_chunks = ckpt_setup
    tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    # tamper with key A's checkpoints, so that using them would show
    for f in _chunk_files(tmp_path, KEY_A):
        with np.load(f) as z:
            data = {k: z[k] for k in z.files}
        data["population"] = np.broadcast_to(data["population"][:, -1:], data["population"].shape).copy()
        data["final_X"] = data["population"][:, 0].copy()  # the chunk's choice is made on the worker
        np.savez(f, **data)
    other = tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_B)
    assert other.resumed_chunks == 0
    assert _same(other, plain)
    # the tampered checkpoints are what key A would read (the check above is meaningful)
    used = tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    assert used.resumed_chunks == n_chunks
    assert not _same(used, plain)


def test_checkpoint_without_the_final_choice_is_resumed(ckpt_setup, quick_problem, tmp_path):
    """A chunk checkpointed before the final choice moved to the workers (search only):
    the choice is made from its population, and the result is the same."""
    t, plain, n_chunks = ckpt_setup
    tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    for f in _chunk_files(tmp_path, KEY_A)[:1]:
        with np.load(f) as z:
            data = {k: z[k] for k in z.files if not k.startswith("final_")}
        np.savez(f, **data)
    again = tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    assert again.resumed_chunks == n_chunks and _same(again, plain)


def test_checkpoint_keys_sharing_a_prefix_are_distinct(ckpt_setup, quick_problem, tmp_path):
    t, plain, _ = ckpt_setup
    tune(t, quick_problem, checkpoint_root=tmp_path, key="0123456789abcdef-config-A")
    other = tune(t, quick_problem, checkpoint_root=tmp_path, key="0123456789abcdef-config-B")
    assert other.resumed_chunks == 0


def test_garbage_checkpoint_is_recomputed(ckpt_setup, quick_problem, tmp_path):
    t, plain, n_chunks = ckpt_setup
    tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    f = _chunk_files(tmp_path, KEY_A)[0]
    f.write_bytes(b"this is not a checkpoint\x00\xff" * 64)
    again = tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    assert again.resumed_chunks == n_chunks - 1
    assert _same(again, plain)
    with np.load(f) as z:  # rewritten as a valid checkpoint
        assert "population" in z.files


@pytest.mark.parametrize("damage", ["truncated", "flipped"])
def test_damaged_zip_checkpoint_is_recomputed(ckpt_setup, quick_problem, tmp_path, damage):
    t, plain, n_chunks = ckpt_setup
    tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    f = _chunk_files(tmp_path, KEY_A)[0]
    raw = f.read_bytes()
    if damage == "truncated":
        f.write_bytes(raw[: len(raw) // 2])
    else:  # flip bytes in the middle of the stored population array (its CRC no longer matches)
        with zipfile.ZipFile(f) as z:
            info = z.getinfo("population.npy")
        start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
        mid = start + info.compress_size // 2
        f.write_bytes(raw[:mid] + bytes(b ^ 0xFF for b in raw[mid : mid + 16]) + raw[mid + 16 :])
    again = tune(t, quick_problem, checkpoint_root=tmp_path, key=KEY_A)
    assert again.resumed_chunks == n_chunks - 1
    assert _same(again, plain)


# --------------------------------------------------------------------------------------
# NSGA-II
# --------------------------------------------------------------------------------------


def test_nsga2_improves_on_its_initial_population_and_keeps_the_constraint(quick_problem, cert_cfg):
    """The final point is feasible (mu <= 1/beta_min on the search grid) and no worse in J
    than the best feasible candidate of the initial population (J grows with both
    objectives on feasible points, and NSGA-II keeps a point weakly dominating it)."""
    from aerogs_cli.design.tuning.ga import seed_candidates
    from aerogs_cli.design.tuning.nsga import nsga2_tune

    pop, gens = 8, 4
    t = cert_cfg.tune.model_copy(update=dict(method="nsga2", population=pop, generations=gens, n_jobs=1))
    sub = quick_problem.subset(np.array([0, 1]))
    seeds = t.seed + np.arange(2)
    res = nsga2_tune(sub, seeds, pop, gens)
    for k in range(2):
        one = sub.subset(np.array([k]))
        rng = np.random.default_rng(int(seeds[k]))  # the initial population nsga2_tune samples
        init = one.xl + rng.uniform(size=(pop, 12)) * (one.xu - one.xl)
        sp = seed_candidates()[:pop]
        init[: len(sp)] = np.clip(sp, one.xl, one.xu)
        ev0 = one.evaluate(init[None])
        feasible = ev0.mu[0] <= 1.0 / one.beta_min
        assert feasible.any(), k  # else the property below is vacuous
        final = one.evaluate(res.X[k][None, None])
        assert final.mu[0, 0] <= 1.0 / one.beta_min, k
        assert final.J[0, 0] <= ev0.J[0, feasible].min() * (1 + 1e-12), k
    Kp, Kd = TuningProblem.gains(res.X)
    for G, (lo, hi) in ((Kp, t.kp_bounds), (Kd, t.kd_bounds)):
        assert np.all(G >= lo * (1 - 1e-12)) and np.all(G <= hi * (1 + 1e-12))
    via = tune(t, sub)  # the tune stage's path (method = "nsga2") gives the same, deterministically
    assert np.array_equal(via.Kp, Kp) and np.array_equal(via.Kd, Kd)


# --------------------------------------------------------------------------------------
# the certificates of gains.h5
# --------------------------------------------------------------------------------------


def _blocks(Kp, Kd, T, w):
    s = 1j * w[:, None]
    K = Kp + Kd * s / (T * s + 1.0)
    return K / (s**2 + K), 1.0 / (s**2 + K)


def _interconnection(a, b, gm, ga):
    """diag(gm I, ga I) [[-diag a, -diag a], [diag b, diag b]] at every frequency."""
    M = np.zeros((len(a), 12, 12), complex)
    i = np.arange(6)
    for r0, c0, val in ((0, 0, -gm * a), (0, 6, -gm * a), (6, 0, ga * b), (6, 6, ga * b)):
        M[:, r0 + i, c0 + i] = val
    return M


def _screen(a, b, gm, ga):
    """sigma_max(D M D^-1) minimised over a fine grid of D = diag(I, d I): an upper bound of mu.

    (With this sparsity D M D^-1 is a permuted block diagonal of the rank-one 2x2 blocks
    [-gm a_i; d ga b_i] [1, 1/d], whose norms are exact.)  Used only to skip the
    frequencies that cannot hold the maximum.
    """
    A = (gm * np.abs(a)) ** 2
    B = (ga * np.abs(b)) ** 2
    best = np.full(len(a), np.inf)
    for d in np.logspace(-6, 6, 1201):
        best = np.minimum(best, np.sqrt(1.0 + 1.0 / d**2) * np.sqrt((A + d * d * B).max(axis=1)))
    return best


def _grid_max_mu(M, screen):
    """max over the grid of mu_bounds(...).upper (and .lower), skipping points whose screen is lower."""
    best_u, best_l, arg, calls = 0.0, 0.0, -1, 0
    for i in np.argsort(-screen):
        if screen[i] <= best_u:
            break
        r = mu_bounds(M[i], (6, 6))
        calls += 1
        assert r.lower <= r.upper * (1 + 1e-9)
        assert r.upper <= screen[i] * (1 + 1e-9)
        if r.upper > best_u:
            best_u, arg = r.upper, int(i)
        best_l = max(best_l, r.lower)
    return best_u, best_l, arg


def test_gains_beta_reaches_beta_min(tune_arts):
    _, arts = tune_arts
    g = arts["tune"]
    beta_min = float(g.attrs["beta_min"])
    assert np.all(g["beta"] >= beta_min), g["beta"]
    np.testing.assert_allclose(g["beta"], 1.0 / g["mu"], rtol=1e-12)
    assert int(g.attrs["n_certified"]) == int((g["beta"] >= beta_min).sum())


def test_gains_beta_agrees_with_general_mu_on_a_dense_grid(tune_arts):
    _, arts = tune_arts
    g, b = arts["tune"], arts["bound"]
    T, e_tol = float(g.attrs["T"]), float(g.attrs["e_tol"])
    w = np.logspace(-2, 4, 2000)
    for k in np.argsort(g["beta"])[:3]:  # the three least robust clusters
        Kp, Kd = g["Kp"][k], g["Kd"][k]
        gm, ga = float(b["gamma_m"][k]), float(b["gamma_a"][k]) / e_tol
        a, bb = _blocks(Kp, Kd, T, w)
        up, lo, i = _grid_max_mu(_interconnection(a, bb, gm, ga), _screen(a, bb, gm, ga))
        # refine between the grid neighbours of the maximum
        wl = np.geomspace(w[max(i - 1, 0)], w[min(i + 1, len(w) - 1)], 41)
        a2, b2 = _blocks(Kp, Kd, T, wl)
        up2, lo2, _ = _grid_max_mu(_interconnection(a2, b2, gm, ga), _screen(a2, b2, gm, ga))
        up, lo = max(up, up2), max(lo, lo2)
        inv_beta = 1.0 / float(g["beta"][k])
        assert up == pytest.approx(inv_beta, rel=0.01), k
        assert lo == pytest.approx(up, rel=1e-6), k  # two full blocks: the bounds meet
        # the reported sup is not below a value mu really takes (beta is not optimistic)
        assert up <= inv_beta * (1 + 1e-6), (k, up, inv_beta)


# --------------------------------------------------------------------------------------
# the global (K = 1) model, tuned once in the tune stage
# --------------------------------------------------------------------------------------


def test_global_gains_are_tuned_in_tune_and_only_read_by_the_controller(tune_arts, cert_cfg, monkeypatch):
    """gains.h5 ``global/*`` holds the one-model gains (regression numbers of the certified
    config, unchanged from when ``simulate`` re-tuned them); building the ``global``
    controller runs no GA."""
    import aerogs_cli.design.tuning as tuning
    from aerogs_cli.laws.factory import global_design

    _, arts = tune_arts
    g, b = arts["tune"], arts["bound"]
    assert g["global/Kp"].shape == g["global/Kd"].shape == (1, 6)
    np.testing.assert_allclose(
        g["global/Kp"][0], [165.51527014, 619.53596114, 328.29550569, 546.58333923, 625.49129615, 388.15751357],
        rtol=1e-8,
    )  # fmt: skip
    # the proven bound over all frequencies (issue 18); the grid value was 1.05881201
    assert g["global/beta"][0] == pytest.approx(1.05902287, rel=1e-8)
    np.testing.assert_allclose(g["global/beta"], 1.0 / g["global/mu"], rtol=1e-12)

    def no_tuning(*a, **k):
        raise AssertionError("the global controller must not re-tune")

    monkeypatch.setattr(tuning, "tune", no_tuning)
    monkeypatch.setattr(BatchGA, "run", no_tuning)
    design, beta = global_design(cert_cfg, b, g)
    assert beta == g["global/beta"][0]
    R = np.real(scipy.linalg.sqrtm(design.M_hat[0]))
    np.testing.assert_allclose(design.Kp_q[0], R @ np.diag(g["global/Kp"][0]) @ R, rtol=1e-9, atol=1e-9)
