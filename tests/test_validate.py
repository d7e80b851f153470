"""Envelope coverage in ``validate``: recomputed from the stored arrays and from the model.

The session pipeline (``tests/certified.toml``) writes ``validation.h5``.  Its test
states are redrawn from the envelope; their top-1 cluster is found by brute force in the
written-out dynamics key; their actual ``||Delta_m||`` and ``||Delta_a||`` are recomputed
by a loop from the model (mass matrix, bias forces, gravity) and the clusters' scaled
nominal; ``inside`` and the ``coverage_*`` attributes are recomputed from the stored
arrays; the blended loop is assembled by hand.  ``blended_mu_upper`` (full gain
matrices, D-scaled bound on a frequency grid) is compared with the closed-form
``peak_mu`` on diagonal loops: two independent computations of the same mu.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from aerogs_cli.artifacts import read_artifact
from aerogs_cli.validation.coverage import blended_mu_upper
from aerogs_cli.robust.frequency import FrequencyGrid
from aerogs_cli.airframe import bias_forces, gravity, mass_matrix
from aerogs_cli.robust import peak_mu
from aerogs_cli.design.sampling import envelope_states


@pytest.fixture(scope="module")
def arts(pipeline):
    names = {"sample": "samples.h5", "cluster": "clusters.h5", "bound": "bounds.h5", "tune": "gains.h5",
             "validate": "validation.h5"}  # fmt: skip
    return {st: read_artifact(pipeline / f, st) for st, f in names.items()}


def _grid(t):
    return FrequencyGrid.of(t)


def _key(sched):
    m, a, b, c = sched[:, 8], sched[:, 9], sched[:, 10], sched[:, 11]
    inertia = [m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12]
    return np.column_stack([sched[:, 0], sched[:, 1], np.sqrt(m), *np.sqrt(inertia)])


def test_validate_passed_on_the_certified_config(arts, cert_cfg):
    v, vc = arts["validate"], cert_cfg.validation
    assert bool(v.attrs["passed"])
    assert v.attrs["envelope_samples"] == vc.envelope_samples
    assert v.attrs["coverage_lookup"] == cert_cfg.scheduler.lookup == "dynamics"
    assert v.attrs["coverage_inside"] >= vc.min_envelope_coverage
    assert min(v.attrs["coverage_mu"], v.attrs["coverage_mu_blend"]) >= vc.min_mu_coverage


def test_test_states_are_fresh_envelope_draws(arts, cert_cfg):
    v, vc = arts["validate"], cert_cfg.validation
    st = envelope_states(cert_cfg.envelope, vc.envelope_samples, vc.envelope_seed)
    for name in ("q", "qd", "payload", "schedule"):
        np.testing.assert_array_equal(v[f"envelope/{name}"], getattr(st, name), err_msg=name)
    # not the calibration states (their own seed), not training configurations
    bc = cert_cfg.bound
    assert vc.envelope_seed != bc.calibration_seed
    cal = envelope_states(cert_cfg.envelope, bc.calibration_batch, (bc.calibration_seed, 0))
    assert not np.isin(v["envelope/q"][:, 4], cal.q[:, 4]).any()
    assert not np.isin(v["envelope/q"][:, 4], arts["sample"]["q"][:, 4]).any()


def test_inside_and_coverage_attrs_from_the_stored_arrays(arts):
    v, b = arts["validate"], arts["bound"]
    top = v["envelope/clusters"][:, 0]
    inside = (v["envelope/delta_m"] <= b["gamma_m"][top]) & (v["envelope/delta_a"] <= b["gamma_a"][top])
    np.testing.assert_array_equal(v["envelope/inside"], inside)
    assert v.attrs["coverage_inside"] == pytest.approx(inside.mean(), abs=1e-15)
    assert v.attrs["coverage_mu"] == pytest.approx((v["envelope/mu_actual"] < 1.0).mean(), abs=1e-15)
    assert v.attrs["coverage_mu_blend"] == pytest.approx((v["envelope/mu_blend"] < 1.0).mean(), abs=1e-15)
    n = len(top)
    for name in ("delta_m", "delta_a", "inside", "mu_actual", "delta_m_blend", "delta_a_blend", "mu_blend"):
        assert v[f"envelope/{name}"].shape == (n,), name


def test_scheduler_assignment_by_brute_force(arts, cert_cfg):
    s, c, v = arts["sample"], arts["cluster"], arts["validate"]
    k = cert_cfg.scheduler.k_neighbors
    cl, w = v["envelope/clusters"], v["envelope/weights"]
    assert cl.shape == w.shape == (len(v["envelope/q"]), k)
    assert all(len(set(row)) == k for row in cl.tolist())
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(np.diff(w, axis=1) <= 1e-15)
    kt, kq = _key(s["schedule"]), _key(v["envelope/schedule"])
    lo, hi = kt.min(axis=0), kt.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    ww = np.asarray(cert_cfg.scheduler.weights)[[0, 1, 8, 9, 10, 11]]
    D = np.linalg.norm(((kq - lo) / span * ww)[:, None] - ((kt - lo) / span * ww)[None], axis=2)
    np.testing.assert_array_equal(cl[:, 0], c["labels"][D.argmin(axis=1)])


def test_actual_errors_recomputed_from_the_model(arts, cert_cfg):
    """delta_m, delta_a (top-1) and their blended counterparts for 40 test states, by a loop."""
    c, b, g, v = arts["cluster"], arts["bound"], arts["tune"], arts["validate"]
    assert str(b.attrs["formulation"]) == "normalized" and str(b.attrs["bias"]) == "gravity"
    model, t = cert_cfg.model, cert_cfg.tune
    n = 40
    q, qd, pay = v["envelope/q"][:n], v["envelope/qd"][:n], v["envelope/payload"][:n]
    M = mass_matrix(model, q, pay)
    N = bias_forces(model, q, qd, pay) - gravity(model, q, pay)
    M_nom = c["M_hat"] * b["nominal_scale"][:, None, None]
    R = [np.real(scipy.linalg.sqrtm(m)) for m in M_nom]
    I = np.eye(6)
    T, e_tol = float(g.attrs["T"]), float(g.attrs["e_tol"])
    Kpb, Kdb, dmb, dab = [], [], [], []
    for i in range(n):
        Minv = np.linalg.inv(M[i])
        k = v["envelope/clusters"][i, 0]
        assert v["envelope/delta_m"][i] == pytest.approx(np.linalg.norm(R[k] @ Minv @ R[k] - I, 2), rel=1e-8)
        assert v["envelope/delta_a"][i] == pytest.approx(np.linalg.norm(R[k] @ Minv @ (c["N_hat_velocity"][k] - N[i])), rel=1e-8)
        # the blended law: nominal, q-space gains and bias are the weighted sums
        ks, w = v["envelope/clusters"][i], v["envelope/weights"][i]
        Mb = sum(wj * M_nom[j] for wj, j in zip(w, ks))
        Kp_q = sum(wj * R[j] @ np.diag(g["Kp"][j]) @ R[j] for wj, j in zip(w, ks))
        Kd_q = sum(wj * R[j] @ np.diag(g["Kd"][j]) @ R[j] for wj, j in zip(w, ks))
        Nb = sum(wj * c["N_hat_velocity"][j] for wj, j in zip(w, ks))
        L = np.real(scipy.linalg.sqrtm(Mb))
        Li = np.linalg.inv(L)
        Kpb.append(Li @ Kp_q @ Li)
        Kdb.append(Li @ Kd_q @ Li)
        dmb.append(np.linalg.norm(L @ Minv @ L - I, 2))
        dab.append(np.linalg.norm(L @ Minv @ (Nb - N[i])))
    np.testing.assert_allclose(v["envelope/delta_m_blend"][:n], dmb, rtol=1e-8)
    np.testing.assert_allclose(v["envelope/delta_a_blend"][:n], dab, rtol=1e-8)
    # validate proves mu < 1 only (rtol = inf): the blend is certified over every weight vector by tune
    mub = blended_mu_upper(np.array(Kpb), np.array(Kdb), T, np.array(dmb), np.array(dab) / e_tol, _grid(t), rtol=np.inf)
    np.testing.assert_allclose(v["envelope/mu_blend"][:n], mub, rtol=1e-6)
    # mu_actual: the top-1 loop at the actual sizes; the full-matrix bound of the same
    # diagonal loop agrees with the closed form (see the next test for the tolerance)
    top = v["envelope/clusters"][:n, 0]
    diag = blended_mu_upper(np.stack([np.diag(x) for x in g["Kp"][top]]), np.stack([np.diag(x) for x in g["Kd"][top]]),
                            T, v["envelope/delta_m"][:n], v["envelope/delta_a"][:n] / e_tol, _grid(t),
                            rtol=0.005)  # fmt: skip
    # both are proven upper bounds of the same sup-mu: mu_actual within 2 % of it (validate's
    # setting), the full-matrix bound within 3 % (finite d grid) and 0.5 % (its rtol here)
    ratio = diag / v["envelope/mu_actual"][:n]
    assert np.all(ratio >= 1 / 1.02 - 1e-3) and np.all(ratio <= 1.03 * 1.005), ratio


@pytest.mark.parametrize("scale", [0.5, 1.0, 1.3])
def test_blended_mu_upper_equals_the_closed_form_on_one_diagonal_loop(arts, cert_cfg, scale):
    """One cluster, diagonal gains: the D-scaled two-block bound on a frequency grid and
    the closed-form refined peak are the same mu.  The grid bound may miss the peak by a
    little (it is not refined) and is above the exact mu at each frequency (a finite d
    grid), so it lies within [-0.1 %, +3 %] of the closed form.  In rotated coordinates
    (Kp -> Q Kp Q^T, Q orthogonal) it is unchanged."""
    g, b, t = arts["tune"], arts["bound"], cert_cfg.tune
    T, e_tol = float(g.attrs["T"]), float(g.attrs["e_tol"])
    Kp, Kd = g["Kp"], g["Kd"]
    gm, ga = b["gamma_m"] * scale, b["gamma_a"] / e_tol * scale
    pk = peak_mu(Kp, Kd, T, gm, ga, w_min=t.w_min, w_max=t.w_max, n_grid=t.n_grid, n_res=t.n_resonance,
                 n_peaks=t.n_peaks).mu_peak  # fmt: skip
    Kp_m, Kd_m = np.stack([np.diag(x) for x in Kp]), np.stack([np.diag(x) for x in Kd])
    up = blended_mu_upper(Kp_m, Kd_m, T, gm, ga, _grid(t), rtol=0.005)
    assert np.all(up >= pk * (1 - 1e-3)) and np.all(up <= pk * 1.03 * 1.005), up / pk
    if scale == 1.0:  # at the bounds the certificate uses: 1 / beta is tune's proven bound,
        # at least the attained peak and within tune's 1e-3 of it
        np.testing.assert_allclose(pk, g["mu_attained"], rtol=1e-6)
        assert np.all(1.0 / g["beta"] >= pk * (1 - 1e-12)) and np.all(1.0 / g["beta"] <= pk * 1.001)
    Q, _ = np.linalg.qr(np.random.default_rng(7).normal(size=(6, 6)))
    rot = blended_mu_upper(Q @ Kp_m @ Q.T, Q @ Kd_m @ Q.T, T, gm, ga, _grid(t), rtol=0.005)
    np.testing.assert_allclose(rot, up, rtol=1e-7)


def test_global_design_is_tuned_on_the_calibrated_global_bounds(arts, cert_cfg):
    """The one-model comparison controller reads bounds.h5 and gains.h5 ``global/*``: its
    nominal is the scaled member mean of every sample, and its beta is the certificate at
    the calibrated global bounds (recomputed from its q-space gains by the closed form)."""
    from aerogs_cli.laws.factory import global_design

    s, b, g, t = arts["sample"], arts["bound"], arts["tune"], cert_cfg.tune
    design, beta = global_design(cert_cfg, b, g)
    np.testing.assert_allclose(design.M_hat[0], s["M"].mean(axis=0) * b["global/nominal_scale"][0], rtol=1e-12)
    np.testing.assert_allclose(design.N_hat[0], (s["N_center"] - s["G"]).mean(axis=0), rtol=1e-12, atol=1e-12)
    # back to the normalised coordinates: R^-1 Kp_q R^-1 is the diagonal of tuned gains
    Ri = np.linalg.inv(np.real(scipy.linalg.sqrtm(design.M_hat[0])))
    Kp, Kd = Ri @ design.Kp_q[0] @ Ri, Ri @ design.Kd_q[0] @ Ri
    np.testing.assert_allclose(Kp, np.diag(np.diag(Kp)), atol=1e-8 * np.abs(Kp).max())
    pk = peak_mu(np.diag(Kp)[None], np.diag(Kd)[None], t.T, b["global/gamma_m"], b["global/gamma_a"] / t.e_tol,
                 w_min=t.w_min, w_max=t.w_max, n_grid=t.n_grid, n_res=t.n_resonance, n_peaks=t.n_peaks).mu_peak  # fmt: skip
    # beta is 1 / the proven bound over every frequency: at most 1 / the attained peak, within 1e-3
    assert 1.0 / (pk[0] * 1.001) <= beta <= 1.0 / pk[0] * (1 + 1e-12)
    assert np.all(b["global/gamma_m"] >= b["global/gamma_m_normalized"])


def _passing_inputs():
    """Synthetic results of a design that passes every rule of the default ``[validation]``
    (min_beta 1, beta_rel_tol 2 %, coverage 99 %, joint 0.1 rad, body 0.5, saturation 5 %)."""
    from aerogs_cli.core.config import ValidateConfig
    from aerogs_cli.validation.coverage import EnvelopeCoverage
    from aerogs_cli.validation.checks import DenseBeta, MonteCarlo

    rules = ValidateConfig(max_diverged=0, max_joint_error=0.1, max_body_error=0.5, max_saturated_fraction=0.05,
                             min_envelope_coverage=0.99, min_mu_coverage=0.99, mc_duration=10.0)  # fmt: skip
    K, n, N = 3, 200, 4
    beta_t = np.array([1.5, 1.2, 2.0])
    dense = DenseBeta(beta_dense=beta_t * 1.005, mu_closed=1 / beta_t, mu_certified=1 / beta_t, w_peak=np.ones(K),
                      ssv_upper=np.full(K, 0.8),
                      ssv_lower=np.full(K, 0.79), w_crit=np.ones(K), det_residual=np.zeros(K))  # fmt: skip
    z = np.zeros(n)
    cov = EnvelopeCoverage(None, np.zeros((n, 1), int), np.ones((n, 1)), z, z, np.ones(n, bool), np.full(n, 0.5), z, z,
                           np.full(n, 0.6))  # fmt: skip
    err = np.tile([0.1, 0.05, 0.05, 0.05, 0.02, 0.03], (N, 1))
    mc = MonteCarlo(err / 3, err, np.zeros(N, bool), np.full(N, np.nan), np.full(N, 0.1), np.zeros((N, 2, 4)),
                    np.zeros((N, 2)), np.zeros((N, 2)), np.zeros((N, 2)))  # fmt: skip
    return rules, beta_t, dense, cov, mc


def _spoil(rule, rules, beta_t, dense, cov, mc):
    """Break exactly one rule; returns (inputs, n_under_calibrated)."""
    from dataclasses import replace

    n_under = 0
    if rule == "min_beta":
        dense = replace(dense, beta_dense=np.r_[0.99, dense.beta_dense[1:]])
        beta_t = np.r_[0.99, beta_t[1:]]
    elif rule == "beta_rel_tol":
        dense = replace(dense, beta_dense=dense.beta_dense * np.r_[1.0, 1.05, 1.0])
    elif rule == "ssv_bounds":
        dense = replace(dense, ssv_lower=np.r_[0.79, 0.81, 0.79])
    elif rule == "envelope_coverage":
        cov = replace(cov, inside=np.arange(len(cov.inside)) >= 3)  # 98.5 % inside
    elif rule == "mu_top1":
        cov = replace(cov, mu_actual=np.where(np.arange(len(cov.mu_actual)) < 3, 1.2, 0.5))
    elif rule == "mu_blended":
        cov = replace(cov, mu_blend=np.where(np.arange(len(cov.mu_blend)) < 3, 1.2, 0.6))
    elif rule == "under_calibrated":
        n_under = 2
    elif rule == "diverged":
        mc = replace(mc, diverged=np.r_[True, False, False, False], diverged_at=np.r_[3.0, np.nan, np.nan, np.nan])
    elif rule == "joint_error":
        mx = mc.max_error.copy()
        mx[2, 5] = 0.11
        mc = replace(mc, max_error=mx)
    elif rule == "body_error":
        mx = mc.max_error.copy()
        mx[1, 0] = 0.6
        mc = replace(mc, max_error=mx)
    elif rule == "saturation":
        mc = replace(mc, saturated_time=np.r_[0.1, 0.6, 0.1, 0.1])  # 6 % of a 10 s run
    return (rules, beta_t, dense, cov, mc), n_under


RULES = {
    "min_beta": "dense beta < 1", "beta_rel_tol": "differs from tune's by up to 5.52 %",
    "ssv_bounds": "lower bound above upper bound", "envelope_coverage": "envelope coverage 98.50 %",
    "mu_top1": "98.50 % of test states, top-1 law", "mu_blended": "98.50 % of test states, blended law",
    "under_calibrated": "2 clusters have too few calibration states", "diverged": "1 Monte Carlo runs diverged",
    "joint_error": "max joint error 0.11 rad > 0.1", "body_error": "max body error 0.6 > 0.5",
    "saturation": "saturated 6.0 % of a run (> 5 %)",
}  # fmt: skip


def test_verdict_passes_synthetic_results_inside_every_rule():
    from aerogs_cli.validation.checks import verdict

    rep = verdict(*_passing_inputs())
    assert rep.passed and rep.reasons == () and len(rep.checks) == 11 and all(ch.passed for ch in rep.checks)
    assert rep.beta_dense_min == pytest.approx(1.2 * 1.005) and rep.beta_max_rel_diff == pytest.approx(0.005)
    assert rep.mc_diverged == 0 and rep.mc_max_joint_error == 0.03 and rep.mc_max_body_error == 0.1
    assert rep.mc_max_saturated_fraction == pytest.approx(0.01)


@pytest.mark.parametrize("rule", list(RULES))
def test_verdict_each_rule_failing_alone_is_the_one_reason(rule):
    from aerogs_cli.validation.checks import verdict

    inputs, n_under = _spoil(rule, *_passing_inputs())
    rep = verdict(*inputs, n_under_calibrated=n_under)
    assert not rep.passed
    assert len(rep.reasons) == 1 and RULES[rule] in rep.reasons[0], rep.reasons
    failed = [ch for ch in rep.checks if not ch.passed]  # the report's rule table says the same
    assert len(failed) == 1 and len(rep.checks) == 11, rep.checks
    assert failed[0].source == ("fixed" if rule in ("ssv_bounds", "under_calibrated") else f"validation.{SOURCES.get(rule, rule)}")


SOURCES = {"envelope_coverage": "min_envelope_coverage", "mu_top1": "min_mu_coverage", "mu_blended": "min_mu_coverage",
           "diverged": "max_diverged", "joint_error": "max_joint_error", "body_error": "max_body_error",
           "saturation": "max_saturated_fraction"}  # fmt: skip


def test_verdict_with_every_run_diverged_has_no_error_maxima():
    from dataclasses import replace

    from aerogs_cli.validation.checks import verdict

    rules, beta_t, dense, cov, mc = _passing_inputs()
    rep = verdict(rules.model_copy(update={"max_diverged": 4}), beta_t, dense, cov, replace(mc, diverged=np.ones(4, bool)))
    assert rep.passed and np.isnan(rep.mc_max_joint_error) and np.isnan(rep.mc_max_saturated_fraction)
