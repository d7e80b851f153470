"""Tests of the closed-loop simulation: scenarios, the plant integration, controllers, metrics.

The replay checks integrate the logged runs again with an independent integrator
(scipy's DOP853 at rtol 1e-11 on the generated equations of motion, not the simulator's
RK4 on the Pinocchio plant) and compare with the next logged row.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from aerogs_cli.airframe import generalized_force
from aerogs_cli.artifacts import FILENAMES, read_artifact
from aerogs_cli.core.config import ScenarioConfig
from aerogs_cli.airframe.actuation import Actuation
from aerogs_cli.design.online import Command
from aerogs_cli.laws.base import ComputedTorque
from aerogs_cli.design.folder import design_of
from aerogs_cli.core.errors import DivergenceError
from aerogs_cli.airframe import (
    PinocchioPlant,
    allocation_matrix,
    bias_forces,
    forward_dynamics,
    gravity,
    input_matrix,
    input_matrix_inverse,
    mass_matrix,
)
from aerogs_cli.simulation import SimulationResult, payload_at, reference, run_metrics, simulate

from .helpers import quick_pipeline_folder

#: Replay tolerances (max abs over coordinates) of one control period: RK4 at 2 kHz on
#: the Pinocchio plant vs DOP853 (rtol 1e-11) on the generated model; observed ~1e-13.
REPLAY_TOL_Q = 1e-9
REPLAY_TOL_QD = 1e-8


@pytest.fixture(scope="module")
def arts(tmp_path_factory):
    folder = quick_pipeline_folder(tmp_path_factory)
    names = {"samples": "sample", "clusters": "cluster", "bounds": "bound", "gains": "tune", "sim": "simulate"}
    return {k: read_artifact(folder / FILENAMES[st], st) for k, st in names.items()}


def _scenario(base: ScenarioConfig, **kw) -> ScenarioConfig:
    data = base.model_dump()
    data.update(kw)
    return ScenarioConfig.model_validate(data)


def _replay_errors(model, q, qd, u, payload, dist, rows, dt):
    """Max |difference| of q and qd after one period from each row, per row."""
    out = []
    for i in rows:
        ui, pi, di = u[i], payload[i], dist[i]

        def rhs(_, y):
            qq, vv = y[:6], y[6:]
            Q = input_matrix(qq)[0] @ ui + di
            return np.concatenate([vv, forward_dynamics(model, qq, vv, pi, Q)[0]])

        sol = solve_ivp(rhs, (0.0, dt), np.concatenate([q[i], qd[i]]), method="DOP853", rtol=1e-11, atol=1e-13)
        assert sol.success
        y = sol.y[:, -1]
        out.append((np.abs(y[:6] - q[i + 1]).max(), np.abs(y[6:] - qd[i + 1]).max()))
    return np.array(out)


# --------------------------------------------------------------------------------------
# scenarios
# --------------------------------------------------------------------------------------


def test_reference_derivatives_match_finite_differences(cert_cfg):
    sc = _scenario(
        cert_cfg.scenario,
        z={"type": "sine", "amplitude": 0.3, "frequency": 2.0, "phase": 0.4, "offset": 1.0},
        phi={"type": "hold", "value": 0.05},
        eps1={"type": "waypoints", "times": [0.5, 1.0, 1.8, 2.5], "values": [0.0, 0.8, -0.5, 0.2]},
        eps2={"type": "sine", "amplitude": 1.2, "frequency": 3.0},
    )
    h = 1e-5
    # interior points, away from the waypoint ends (where q_ddot jumps to 0)
    t = np.r_[np.linspace(0.0, 0.45, 7), np.linspace(0.55, 2.45, 23), np.linspace(2.55, 3.0, 5)]
    q, qd, qdd = reference(sc, t)
    assert q.shape == qd.shape == qdd.shape == (len(t), 6)
    qp, qdp, _ = reference(sc, t + h)
    qm, qdm, _ = reference(sc, t - h)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * h), atol=1e-5)
    # the hold and the waypoints themselves
    np.testing.assert_array_equal(q[:, 1], 0.05)
    np.testing.assert_array_equal(qd[:, 1], 0.0)
    wq, wqd, _ = reference(sc, [0.5, 1.0, 1.8, 2.5])
    np.testing.assert_allclose(wq[:, 4], [0.0, 0.8, -0.5, 0.2], atol=1e-12)
    np.testing.assert_allclose(wqd[[0, -1], 4], 0.0, atol=1e-12)  # clamped ends
    before, after = t < 0.5, t > 2.5
    np.testing.assert_allclose(q[before, 4], 0.0, atol=1e-12)
    np.testing.assert_allclose(q[after, 4], 0.2, atol=1e-12)
    assert np.all(qd[before | after, 4] == 0.0) and np.all(qdd[before | after, 4] == 0.0)


def test_payload_at_switch_times_lag_and_scale(cert_cfg):
    sc = cert_cfg.scenario  # events at 0, 1, 2 s
    ev = sc.payload
    table = np.array([[e.mass, *e.dims] for e in ev])
    t = np.array([0.0, 0.5, 1.0 - 1e-9, 1.0, 1.5, 2.0 - 1e-9, 2.0, 2.9])
    idx = np.array([0, 0, 0, 1, 1, 1, 2, 2])
    np.testing.assert_array_equal(payload_at(sc, t), table[idx])
    lag = 0.25
    tl = np.array([0.0, 1.0, 1.25 - 1e-9, 1.25, 2.2, 2.25, 2.9])
    il = np.array([0, 0, 0, 1, 1, 2, 2])
    got = payload_at(sc, tl, lag=lag, mass_scale=0.5)
    expected = table[il].copy()
    expected[:, 0] *= 0.5
    np.testing.assert_array_equal(got, expected)
    assert payload_at(sc, [-1.0]).shape == (1, 4)
    np.testing.assert_array_equal(payload_at(sc, [-1.0])[0], table[0])


# --------------------------------------------------------------------------------------
# plant
# --------------------------------------------------------------------------------------


def test_generated_model_matches_pinocchio_plant(cert_cfg):
    model = cert_cfg.model
    plant = PinocchioPlant(model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = np.r_[rng.uniform(-1, 1), rng.uniform(-0.6, 0.6, 3), rng.uniform(-1.5, 1.5, 2)]
        qd = rng.uniform(-2, 2, 6)
        pay = np.r_[rng.uniform(0, 1), rng.uniform(0.01, 0.6, 3)]
        Q = rng.normal(0, 5, 6) + np.r_[60.0, 0, 0, 0, 0, 0]
        plant.set_payload(pay)
        a_gen = forward_dynamics(model, q, qd, pay, Q)[0]
        a_pin = plant.forward_dynamics(q, qd, Q)
        np.testing.assert_allclose(a_pin, a_gen, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(plant.mass_matrix(q), mass_matrix(model, q, pay)[0], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(plant.bias_forces(q, qd), bias_forces(model, q, qd, pay)[0], rtol=1e-10, atol=1e-10)


def test_replay_of_the_quick_simulation(arts, cert_cfg):
    s = arts["sim"]
    t, q, qd, u, pay, dist = (s[k] for k in ("t", "q", "qd", "u", "payload", "disturbance"))
    n = len(t)
    dt = 1.0 / cert_cfg.simulate.control_rate
    np.testing.assert_allclose(np.diff(t), dt, rtol=1e-9)
    # the logged true payload is the scenario's
    np.testing.assert_array_equal(pay, payload_at(cert_cfg.scenario, t))
    switch_rows = [int(np.argmax(t >= e.t)) for e in cert_cfg.scenario.payload[1:]]
    assert all(0 < r < n - 1 for r in switch_rows)
    special = {0, n - 2} | {r + d for r in switch_rows for d in (-2, -1, 0, 1)}
    rows = sorted(set(np.linspace(0, n - 2, 44).astype(int).tolist()) | special)
    assert len(rows) >= 50
    err = _replay_errors(cert_cfg.model, q, qd, u, pay, dist, rows, dt)
    assert err[:, 0].max() < REPLAY_TOL_Q, err[:, 0].max()
    assert err[:, 1].max() < REPLAY_TOL_QD, err[:, 1].max()


def test_replay_with_disturbance_noise_delay_and_lag(cert_cfg):
    sc = _scenario(cert_cfg.scenario, duration=0.3, payload=[
        {"t": 0.0, "mass": 0.25, "dims": [0.1, 0.02, 0.02]},
        {"t": 0.15, "mass": 1.0, "dims": [0.6, 0.08, 0.08]},
    ])  # fmt: skip
    sim = cert_cfg.simulate.model_copy(update=dict(
        noise_q=1e-4, noise_qd=1e-3, noise_seed=3, delay_steps=2, declared_lag=0.02, declared_mass_scale=0.9,
        disturbance=(1.0, 0.05, -0.05, 0.02, 0.1, -0.1), disturbance_start=0.05, disturbance_end=0.2,
    ))  # fmt: skip
    r = simulate(cert_cfg.model, ComputedTorque(cert_cfg.model, 20.0), sc, sim, k=1, T=cert_cfg.tune.T)
    dt = 1.0 / sim.control_rate
    assert np.any(r.disturbance != 0) and np.any(r.disturbance == 0)
    np.testing.assert_array_equal(r.payload_declared, payload_at(sc, r.t, lag=0.02, mass_scale=0.9))
    rows = list(range(20, 30)) + list(range(70, 80)) + list(range(95, 105)) + [148]
    err = _replay_errors(cert_cfg.model, r.q, r.qd, r.u, r.payload, r.disturbance, rows, dt)
    assert err[:, 0].max() < REPLAY_TOL_Q and err[:, 1].max() < REPLAY_TOL_QD, err.max(axis=0)


def test_replay_across_an_off_grid_payload_switch(cert_cfg):
    sc = _scenario(cert_cfg.scenario, duration=0.2, payload=[
        {"t": 0.0, "mass": 0.25, "dims": [0.1, 0.02, 0.02]},
        {"t": 0.1007, "mass": 1.0, "dims": [0.6, 0.08, 0.08]},
    ])  # fmt: skip
    sim = cert_cfg.simulate
    r = simulate(cert_cfg.model, ComputedTorque(cert_cfg.model, 20.0), sc, sim, k=1, T=cert_cfg.tune.T)
    np.testing.assert_array_equal(r.payload, payload_at(sc, r.t))
    err = _replay_errors(cert_cfg.model, r.q, r.qd, r.u, r.payload, r.disturbance, [49, 50, 51, 52, 60], 1.0 / sim.control_rate)
    assert err[:, 0].max() < REPLAY_TOL_Q and err[:, 1].max() < REPLAY_TOL_QD, err


# --------------------------------------------------------------------------------------
# controllers
# --------------------------------------------------------------------------------------


def test_computed_torque_tracks_and_recovers_from_rest(cert_cfg):
    cfg = cert_cfg
    ct = ComputedTorque(cfg.model, cfg.simulate.computed_torque_wn)
    runs = {}
    for init in ("reference", "rest"):
        sc = _scenario(cfg.scenario, initial=init)
        runs[init] = simulate(cfg.model, ct, sc, cfg.simulate, k=1, T=cfg.tune.T)
    for init, r in runs.items():
        e = r.q_des - r.q
        rmse = np.sqrt((e**2).mean(axis=0))
        assert np.all(rmse[4:] < 5e-3), (init, rmse)  # joints, rad
        assert np.all(rmse[:4] < 1e-3), (init, rmse)  # z (m) and attitude (rad)
        assert not r.saturated.any()
    r = runs["rest"]
    t = r.t
    e = np.abs(r.q_des - r.q).max(axis=1)
    ed = np.abs(r.qd_des - r.qd).max(axis=1)
    # eps1, eps2 sines start at full speed, amplitude x frequency
    peak = max(cfg.scenario.eps1.amplitude * cfg.scenario.eps1.frequency, cfg.scenario.eps2.amplitude * cfg.scenario.eps2.frequency)
    assert ed[0] == pytest.approx(peak)
    assert e[t >= 1.0].max() < 0.25 * e[t < 0.1].max()
    assert ed[(t >= 0.5) & (t < 1.0)].max() < 0.01 * ed[0]
    # the transient dies out: after 1 s both runs follow the same trajectory
    late = t >= 1.0
    assert np.abs(runs["rest"].q[late] - runs["reference"].q[late]).max() < 1e-6


def test_scheduled_controller_weights_and_law(arts, cert_cfg):
    cfg = cert_cfg
    samples, clusters, bounds, gains, sim = (arts[k] for k in ("samples", "clusters", "bounds", "gains", "sim"))
    bc = design_of(samples, clusters, bounds, gains).controller("scheduled", cfg)
    ctrl = bc.controller
    k = cfg.scheduler.k_neighbors
    assert bc.k == k
    assert cfg.bound.bias == "gravity" and str(gains.attrs["formulation"]) == "normalized"
    # independent pieces: the dynamics key of every sample (joints, sqrt of the payload
    # mass and of its central inertias; velocities left out), normalised by its training
    # range and weighted by the schedule slots' weights; per-cluster constants
    assert cfg.scheduler.lookup == "dynamics"

    def key(sched):
        sched = np.atleast_2d(sched)
        m, a, b, c = sched[:, 8], sched[:, 9], sched[:, 10], sched[:, 11]
        inertia = [m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12]
        return np.column_stack([sched[:, 0], sched[:, 1], np.sqrt(m), *np.sqrt(inertia)])

    K_train = key(samples["schedule"])
    low, high = K_train.min(axis=0), K_train.max(axis=0)
    span = np.where(high > low, high - low, 1.0)
    wts = np.asarray(cfg.scheduler.weights, float)[[0, 1, 8, 9, 10, 11]]
    Z = (K_train - low) / span * wts
    labels = clusters["labels"]
    M_hat = clusters["M_hat"] * bounds["nominal_scale"][:, None, None]
    R = [np.real(scipy.linalg.sqrtm(M)) for M in M_hat]
    Kp_q = [R[c] @ np.diag(gains["Kp"][c]) @ R[c] for c in range(len(R))]
    Kd_q = [R[c] @ np.diag(gains["Kd"][c]) @ R[c] for c in range(len(R))]
    N_v = clusters["N_hat_velocity"]
    t = sim["t"]
    _, _, qdd_des_all = reference(cfg.scenario, t)
    rng = np.random.default_rng(0)
    for i in np.linspace(0, len(t) - 1, 25).astype(int):
        q = sim["q"][i] + rng.normal(0, 0.02, 6)
        qd = sim["qd"][i] + rng.normal(0, 0.05, 6)
        q_des, qd_des, qdd_des, pay = sim["q_des"][i], sim["qd_des"][i], qdd_des_all[i], sim["payload_declared"][i]
        cmd = ctrl(q, qd, q_des, qd_des, qdd_des, pay)
        assert cmd.clusters.shape == cmd.weights.shape == (k,)
        assert cmd.weights.sum() == pytest.approx(1.0, abs=1e-12)
        assert np.all(cmd.weights > 0)
        # the lookup by brute force: the returned distinct clusters are the nearest
        # clusters (by their nearest sample), in order, weighted by 1 / (d + eps)
        z = (key(np.r_[q[4:6], qd, pay])[0] - low) / span * wts
        d = np.sqrt(((Z - z) ** 2).sum(axis=1))
        order = np.argsort(d, kind="stable")
        by_cluster = list(dict.fromkeys(labels[order].tolist()))
        dmin = {c: d[labels == c].min() for c in by_cluster}
        found = list(dict.fromkeys(cmd.clusters.tolist()))
        assert found == by_cluster[: len(found)]
        dist = np.array([dmin[c] for c in cmd.clusters.tolist()])
        w = 1.0 / (dist + cfg.scheduler.eps)
        np.testing.assert_allclose(cmd.weights, w / w.sum(), rtol=1e-9)
        # the law, cluster by cluster
        e, ed = q_des - q, qd_des - qd
        laws = [M_hat[c] @ qdd_des + Kd_q[c] @ ed + Kp_q[c] @ e + N_v[c] for c in cmd.clusters]
        Q = np.tensordot(cmd.weights, np.array(laws), axes=1) + gravity(cfg.model, q, pay)[0]
        np.testing.assert_allclose(cmd.Q, Q, rtol=1e-9, atol=1e-9 * np.abs(Q).max())


def test_scheduled_controller_blends_k_distinct_clusters(arts, cert_cfg):
    samples, clusters, bounds, gains, sim = (arts[k] for k in ("samples", "clusters", "bounds", "gains", "sim"))
    k = cert_cfg.scheduler.k_neighbors
    assert k <= len(clusters["M_hat"])
    # the quick pipeline's own run
    assert all(len(set(row.tolist())) == k for row in sim["neighbors"])


def test_actuation_saturation_and_allocation(cert_cfg):
    model = cert_cfg.model
    A = allocation_matrix(model)
    on, off = Actuation(model, saturation=True), Actuation(model, saturation=False)
    rng = np.random.default_rng(4)
    n_sat = 0
    for j in range(40):
        q = np.r_[1.0, rng.uniform(-0.4, 0.4, 3), rng.uniform(-1.5, 1.5, 2)]
        scale = 1.0 if j < 20 else 30.0  # the second half saturates
        Q = np.r_[60.0, 0, 0, 0, 0, 0] + rng.normal(0, 1, 6) * scale
        a = on(q, Q)
        assert np.all(a.thrusts >= model.thrust_min) and np.all(a.thrusts <= model.thrust_max)
        np.testing.assert_allclose(a.u[:4], A @ a.thrusts, rtol=1e-12, atol=1e-12)
        assert np.all(np.abs(a.u[4:]) <= model.joint_torque_max)
        u_req = input_matrix_inverse(q)[0] @ Q
        if a.saturated:
            n_sat += 1
        else:
            np.testing.assert_allclose(a.u, u_req, rtol=1e-12, atol=1e-12)
        b = off(q, Q)
        np.testing.assert_allclose(b.u, u_req, rtol=1e-12, atol=1e-12)  # u = B(q)^-1 Q (closed form vs matrix)
        np.testing.assert_allclose(generalized_force(q, b.u), Q, rtol=1e-12, atol=1e-10)
        assert not b.saturated
        np.testing.assert_allclose(A @ b.thrusts, b.u[:4], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(input_matrix(q)[0] @ b.u, Q, rtol=1e-12, atol=1e-12)
    assert 0 < n_sat < 40


class _Zero:
    def batch(self, q, qd, q_des, qd_des, qdd_des, payload):
        B = len(q)
        return Command(Q=np.zeros((B, 6)), clusters=np.zeros((B, 0), dtype=np.int64), weights=np.zeros((B, 0)))


def test_free_fall_raises_divergence_with_a_finite_state(cert_cfg):
    cfg = cert_cfg
    with pytest.raises(DivergenceError) as info:
        simulate(cfg.model, _Zero(), cfg.scenario, cfg.simulate, k=1, T=cfg.tune.T)
    exc = info.value
    assert 0.0 < exc.time <= cfg.scenario.duration
    # free fall from z = 1: the 3 m envelope is left at t ~ sqrt(2 * 3 / g)
    assert exc.time == pytest.approx(np.sqrt(2 * cfg.simulate.divergence_error / cfg.model.g), abs=0.02)
    state = np.asarray(exc.state)
    assert state.shape == (12,) and np.all(np.isfinite(state))
    assert "diverged" in str(exc) and "nan" not in str(exc).lower()


def test_run_metrics_counts_switches():
    active = np.array([0, 0, 3, 3, 3, 1, 1, 3, 0, 0, 0, 2, 2, 2])
    manual = sum(1 for a, b in zip(active[:-1], active[1:]) if a != b)
    n, k = len(active), 2
    z6, z4 = np.zeros((n, 6)), np.zeros((n, 4))
    nb = np.stack([active, (active + 1) % 4], axis=1)
    r = SimulationResult(
        t=np.arange(n) * 0.01, q=z6, qd=z6, q_des=z6 + 0.1, qd_des=z6, u=np.ones((n, 6)), Q=z6, disturbance=z6,
        payload=z4, payload_declared=z4, rotor_thrust=np.ones((n, 4)), neighbors=nb, weights=np.full((n, k), 0.5),
        saturated=np.zeros(n, dtype=bool), compute_time=np.full(n, 1e-4),
    )  # fmt: skip
    m = run_metrics(r)
    assert manual == 5
    assert m.switches == manual
    assert m.unique_clusters == 4
    np.testing.assert_allclose(m.rmse, 0.1)
    assert m.saturated_time == 0.0


def test_sensor_noise_is_seeded(cert_cfg):
    cfg = cert_cfg
    sc = _scenario(cfg.scenario, duration=0.2)
    ct = ComputedTorque(cfg.model, cfg.simulate.computed_torque_wn)

    def run(seed):
        sim = cfg.simulate.model_copy(update=dict(noise_q=1e-3, noise_qd=1e-2, noise_seed=seed))
        return simulate(cfg.model, ct, sc, sim, k=1, T=cfg.tune.T)

    a, b, c = run(5), run(5), run(6)
    fields = [f for f in SimulationResult.__dataclass_fields__ if f != "compute_time"]
    for f in fields:
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert not np.array_equal(a.u, c.u)
    assert not np.array_equal(a.q[1:], c.q[1:])
    np.testing.assert_array_equal(a.q_des, c.q_des)


def test_plant_integrate_matches_rk4_on_the_generated_model(cert_cfg):
    """PinocchioPlant.integrate (the simulator's inner loop) against RK4 written here on
    the generated model: same scheme, two implementations of the dynamics."""
    from aerogs_cli.airframe import PinocchioPlant, forward_dynamics, generalized_force

    m = cert_cfg.model
    pay = np.array([0.7, 0.4, 0.05, 0.06])
    plant = PinocchioPlant(m)
    plant.set_payload(pay)
    rng = np.random.default_rng(3)
    q = np.r_[1.0, rng.uniform(-0.3, 0.3, 3), rng.uniform(-1.2, 1.2, 2)]
    qd = rng.normal(size=6) * 0.5
    u = np.array([70.0, 0.3, -0.2, 0.05, 2.0, -1.0])
    dist = np.array([0.0, 0.1, 0.0, 0.0, 0.0, 0.2])
    h, steps = 5e-4, 8

    def acc(x, v):
        return forward_dynamics(m, x, v, pay, generalized_force(x, u) + dist)[0]

    x, v = q.copy(), qd.copy()
    for _ in range(steps):
        k1 = acc(x, v)
        k2 = acc(x + 0.5 * h * v, v + 0.5 * h * k1)
        k3 = acc(x + 0.5 * h * (v + 0.5 * h * k1), v + 0.5 * h * k2)
        k4 = acc(x + h * (v + 0.5 * h * k2), v + h * k3)
        x, v = x + h / 6 * (v + 2 * (v + 0.5 * h * k1) + 2 * (v + 0.5 * h * k2) + (v + h * k3)), v + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    xq, xv = plant.integrate(q, qd, u, dist, h, steps)
    np.testing.assert_allclose(xq, x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xv, v, rtol=0, atol=1e-10)
    assert np.abs(xq - q).max() > 1e-3  # the state moved: the comparison is not trivial


def test_flight_controller_steps_one_vehicle_like_the_simulator(cert_cfg, arts):
    """The user-facing step API gives the same inputs as the simulator logged."""
    from aerogs_cli.design.online import FlightController

    cfg = cert_cfg
    bc = design_of(arts["samples"], arts["clusters"], arts["bounds"], arts["gains"]).controller("scheduled", cfg)
    sim = arts["sim"]
    fc = FlightController(bc.controller, Actuation(cfg.model), cfg.tune.T, 1.0 / cfg.simulate.control_rate)
    for i in range(60):  # noise-free log: the measured state is the logged state
        st = fc.step(sim["q"][i], sim["qd"][i], sim["q_des"][i], sim["qd_des"][i],
                     reference(cfg.scenario, [sim["t"][i]])[2][0], sim["payload_declared"][i])  # fmt: skip
        np.testing.assert_allclose(st.u, sim["u"][i], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(st.rotor_thrusts, sim["rotor_thrust"][i], rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(st.clusters, sim["neighbors"][i])
        assert st.joint_torques.shape == (2,) and abs(st.weights.sum() - 1.0) < 1e-12
