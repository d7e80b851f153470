"""The flight code at n = 9: the C law, the compiled closed loop, the export and the target
harness on the 5-DOF arm airframe of ``configs/borinot-arm5.toml`` (Borinot's base and six
rotors, hextilt's arm), against independent Python/Pinocchio computations.

* A synthetic scheduled law (random per-cluster SPD inertias and gains, a centroids lookup
  whose key reads the five joints, a velocity, the payload mass and the square root of a
  central inertia; gravity online from the airframe's model tables): the C blend against a
  numpy transcription of the law with Pinocchio's gravity, 1e-12 relative (double).
* Exact computed torque: the C step (CRBA and RNEA over the tables) against Pinocchio's M
  and N of the airframe, 1e-12 relative; its compiled closed loop (RK4 on ABA over the
  tables) against a Python loop on Pinocchio's ``aba`` (composite root), q to 1e-10.
* ``aerogs export`` of both laws at n = 9 compiles with ``-std=c99 -Wall -Wextra -Werror
  -pedantic`` in double and float, and ``example.c`` prints the runtime library's commands.
* The Cortex-M7 build of that export steps like its x86 build (when the cross toolchain is
  installed).
"""

from __future__ import annotations

import dataclasses
import subprocess

import numpy as np
import pytest

from aerogs_cli.core.config import load_config
from aerogs_cli.core.errors import CompilerError

from .conftest import ROOT

N = 9
WN = 12.0


@pytest.fixture(scope="module")
def arm5():
    from aerogs_cli.airframe import airframe

    cfg = load_config(ROOT / "configs" / "borinot-arm5.toml")
    af = airframe(cfg)
    assert af.n == N and af.rotors.count == 6
    return cfg, af


def _runtime_or_skip(precision="double"):
    from aerogs_cli.flight import load_runtime

    try:
        return load_runtime(precision, n=N)
    except CompilerError as exc:
        pytest.skip(f"no C runtime: {exc}")


def _spd(rng, K, scale):
    A = rng.normal(size=(K, N, N))
    return scale * (np.einsum("kij,klj->kil", A, A) / N + np.eye(N))


def _synthetic(af, *, symmetric=True, seed=0, K=7, k=3):
    """A scheduled law at n = 9 (random clusters, centroids lookup), gravity online."""
    from aerogs_cli.flight.lookup import LookupTables
    from aerogs_cli.flight.tables import law_tables
    from aerogs_cli.laws.base import ComputedTorque

    rng = np.random.default_rng(seed)
    M, Kp, Kd = _spd(rng, K, 0.3), _spd(rng, K, 40.0), _spd(rng, K, 6.0)
    if not symmetric:
        Kp = Kp + rng.normal(size=Kp.shape)  # the C tables then hold full matrices
    S = 2 * N
    # joints, a velocity (q_dot of joint 1), m_p, sqrt(m_p), sqrt of the payload's I_zz
    source = np.array([0, 1, 2, 3, 4, N - 4 + 4, S - 4, S + 3, S + 6], np.int32)
    d = len(source)
    lk = LookupTables(mode="centroids", searches="centroids", k=k, eps=1e-3, n_clusters=K, key_source=source,
                      key_low=rng.uniform(-0.5, 0.0, d), key_span=rng.uniform(0.5, 1.5, d),
                      key_weight=rng.uniform(0.5, 2.0, d), centroids=rng.uniform(-0.5, 1.5, (K, d)),
                      group_values=[np.zeros((0, 1))], key_group=np.zeros(d, np.int32),
                      key_column=np.zeros(d, np.int32), labels=np.full(1, -1, np.int16), n_samples=0)  # fmt: skip
    base = law_tables(ComputedTorque(af, WN), af, saturation=True, T=0.02, dt=1 / 400)
    return dataclasses.replace(base, kind="scheduled", M_hat=M, N_hat=rng.normal(size=(K, N)), Kp=Kp, Kd=Kd,
                               gravity_online=True, lookup=lk, ct_gains=(0.0, 0.0))  # fmt: skip


def _reference_blend(lt, af, q, qd, q_des, qd_des, qdd_des, pay):
    """The scheduled law in numpy, gravity from Pinocchio (the airframe's free-flyer model)."""
    lk = lt.lookup
    S = 2 * N
    sched = np.concatenate([q[:, 4:], qd, pay], axis=1)
    m, a, b, c = pay.T
    inert = np.stack([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)], axis=1) / 12.0
    f = np.concatenate([sched, inert, np.sqrt(np.maximum(m, 0))[:, None], np.sqrt(np.maximum(inert, 0))], axis=1)
    assert f.shape[1] == S + 7
    key = (f[:, lk.key_source] - lk.key_low) / lk.key_span * lk.key_weight
    dist = np.sqrt(((key[:, None, :] - lk.centroids[None]) ** 2).sum(axis=2))
    idx = np.argsort(dist, axis=1)[:, : lk.k]
    dk = np.take_along_axis(dist, idx, 1)
    w = 1.0 / (dk + lk.eps)
    w /= w.sum(axis=1, keepdims=True)
    blend = {nm: np.einsum("bk,bk...->b...", w, getattr(lt, nm)[idx]) for nm in ("M_hat", "Kp", "Kd", "N_hat")}
    Q = (np.einsum("bij,bj->bi", blend["M_hat"], qdd_des) + np.einsum("bij,bj->bi", blend["Kd"], qd_des - qd)
         + np.einsum("bij,bj->bi", blend["Kp"], q_des - q) + blend["N_hat"])  # fmt: skip
    return Q + af.gravity(q, pay), idx


def _states(rng, B):
    q = np.column_stack([1.0 + rng.normal(size=B) * 0.1, rng.uniform(-0.3, 0.3, (B, 3)), rng.uniform(-0.5, 0.5, (B, 5))])
    qd = rng.normal(size=(B, N)) * 0.5
    pay = np.column_stack([rng.uniform(0, 0.2, B), rng.uniform(0.03, 0.08, (B, 3))])
    return q, qd, q + rng.normal(size=(B, N)) * 0.05, qd + rng.normal(size=(B, N)) * 0.1, rng.normal(size=(B, N)), pay


@pytest.mark.parametrize("symmetric", [True, False])
def test_c_blend_at_n9_equals_numpy_law_with_pinocchio_gravity(arm5, symmetric):
    from aerogs_cli.flight import CDesign, CompiledLaw

    _, af = arm5
    lt = _synthetic(af, symmetric=symmetric)
    assert lt.n == N and lt.symmetric == symmetric and lt.model.n == N
    x = _states(np.random.default_rng(3), 300)
    rt = _runtime_or_skip()
    got = CompiledLaw(CDesign(lt, rt)).batch(*x)
    Q, idx = _reference_blend(lt, af, *x)
    np.testing.assert_array_equal(got.clusters, idx)
    assert np.max(np.abs(got.Q - Q)) / np.max(np.abs(Q)) <= 1e-12
    assert np.max(np.abs(af.gravity(x[0], x[5]))) > 10.0  # gravity is in Q (the vehicle's weight)
    fl = CompiledLaw(CDesign(lt, _runtime_or_skip("float"))).batch(*x)
    same = (fl.clusters == idx).all(axis=1)
    assert same.mean() > 0.95
    assert np.max(np.abs(fl.Q[same] - Q[same])) / np.max(np.abs(Q)) <= 1e-4


def test_c_computed_torque_at_n9_equals_pinocchio(arm5):
    from aerogs_cli.flight import CDesign, CompiledLaw
    from aerogs_cli.flight.tables import law_tables
    from aerogs_cli.laws.base import ComputedTorque

    _, af = arm5
    law = ComputedTorque(af, WN)
    lt = law_tables(law, af, saturation=True, T=0.02, dt=1 / 400)
    assert lt.kind == "computed-torque" and lt.n == N
    q, qd, q_des, qd_des, qdd_des, pay = _states(np.random.default_rng(4), 60)
    got = CompiledLaw(CDesign(lt, _runtime_or_skip())).batch(q, qd, q_des, qd_des, qdd_des, pay)
    y = qdd_des + law.kd * (qd_des - qd) + law.kp * (q_des - q)
    ref = np.einsum("bij,bj->bi", af.mass_matrix(q, pay), y) + af.bias_forces(q, qd, pay)
    assert np.max(np.abs(got.Q - ref)) / np.max(np.abs(ref)) <= 1e-12
    # and the Python law itself (Pinocchio plant per payload) says the same
    assert np.max(np.abs(law.batch(q, qd, q_des, qd_des, qdd_des, pay).Q - ref)) / np.max(np.abs(ref)) <= 1e-12


def _inputs(dt_c, sub, n_steps, seed=1):
    """A 5-joint sine flight with payload switches, as the simulator's BatchInputs (B = 1)."""
    from aerogs_cli.simulation.simulator import BatchInputs

    t = np.arange(n_steps + 1) * dt_c
    amp, freq = np.array([0.4, -0.3, 0.3, 0.2, -0.25]), np.array([1.0, 0.7, 1.3, 0.9, 1.1])
    w = 2 * np.pi * freq
    q_des = np.zeros((n_steps + 1, N))
    q_des[:, 0] = 1.0
    q_des[:, 4:] = amp * np.sin(np.outer(t, w))
    qd_des = np.zeros_like(q_des)
    qd_des[:, 4:] = amp * w * np.cos(np.outer(t, w))
    qdd_des = np.zeros_like(q_des)
    qdd_des[:, 4:] = -amp * w * w * np.sin(np.outer(t, w))
    pay = np.tile([0.05, 0.03, 0.03, 0.03], (n_steps, 1))
    pay[n_steps // 3 :] = [0.2, 0.08, 0.08, 0.08]
    pay[2 * n_steps // 3 :] = 0.0
    rng = np.random.default_rng(seed)
    noise_q, noise_qd = rng.normal(size=(1, n_steps, N)) * 1e-3, rng.normal(size=(1, n_steps, N)) * 1e-2
    return BatchInputs(n_steps, sub, dt_c, dt_c / sub, t[:-1], q_des[None], qd_des[None], qdd_des[None], pay[None],
                       pay[None], np.zeros((n_steps, N)), noise_q, noise_qd, q_des[None, 0].copy(),
                       qd_des[None, 0].copy())  # fmt: skip


def _reference_loop(af, inp, alpha, kp, kd, delay):
    """simulate_batch's loop for one scenario: computed torque on the airframe's Pinocchio
    model, its actuation (minimum-norm allocation, saturation), RK4 on Pinocchio's aba."""
    law, plant = af.plant(), af.plant()
    x, v = inp.x_q[0].copy(), inp.x_qd[0].copy()
    log_q = np.zeros((inp.n, N))
    hist, qf = [], None
    for i in range(inp.n):
        log_q[i] = x
        hist.append((x + inp.noise_q[0, i], v + inp.noise_qd[0, i]))
        mq, mqd = hist[max(0, i - delay)]
        qf = mqd.copy() if qf is None else qf + alpha * (mqd - qf)
        law.set_payload(inp.pay_decl[0, i])
        y = inp.qdd_des[0, i] + kd * (inp.qd_des[0, i] - qf) + kp * (inp.q_des[0, i] - mq)
        Q = law.mass_matrix(mq) @ y + law.bias_forces(mq, qf)
        _, u, _ = af.allocate(af.inputs_from_force(mq, Q))
        plant.set_payload(inp.pay_true[0, i])
        x, v = plant.integrate(x, v, u[0], inp.dist[i], inp.h, inp.sub)
    return log_q


def test_compiled_loop_at_n9_equals_pinocchio_loop(arm5):
    from aerogs_cli.flight import CDesign
    from aerogs_cli.flight.closed_loop import simulate_compiled
    from aerogs_cli.flight.tables import filter_alpha, law_tables
    from aerogs_cli.laws.base import ComputedTorque

    cfg, af = arm5
    dt = 1.0 / cfg.simulate.control_rate
    sub = int(round(cfg.simulate.plant_rate / cfg.simulate.control_rate))
    law = ComputedTorque(af, WN)
    lt = law_tables(law, af, saturation=True, T=cfg.tune.T, dt=dt)
    design = CDesign(lt, _runtime_or_skip())
    inp = _inputs(dt, sub, int(round(2.0 / dt)))
    sim = cfg.simulate.model_copy(update={"delay_steps": 1})
    res = simulate_compiled(af, law, inp, sim, k=1, T=cfg.tune.T, design=design)[0]
    assert hasattr(res, "q"), res
    assert res.q.shape == (inp.n, N) and res.rotor_thrust.shape == (inp.n, 6)
    ref = _reference_loop(af, inp, filter_alpha(cfg.tune.T, dt), law.kp, law.kd, 1)
    err = np.max(np.abs(res.q - ref))
    assert err <= 1e-10, err
    # a real flight: every joint follows its sine, the payload switches move the base
    assert np.all(np.max(np.abs(res.q[:, 4:]), axis=0) > 0.15) and np.max(np.abs(res.q[:, 0] - 1.0)) > 1e-4


def _strict_example(folder, precision, tmp_path):
    from aerogs_cli.core.toolchain import compiler

    flags = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2"] + (["-DAEROGS_FLOAT"] if precision == "float" else [])
    exe = tmp_path / f"example-{precision}"
    subprocess.run([*compiler(), *flags, "-o", str(exe), str(folder / "example.c"), str(folder / "aerogs.c"), "-lm"],
                   check=True, capture_output=True, text=True)  # fmt: skip
    first = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()[0].split()
    # "step 0 thrust T1 .. T6 joint_torque t1 .. t5 clusters ..."
    return np.array([float(v) for v in first[3:9] + first[10:15]])


@pytest.mark.parametrize("kind", ["scheduled", "computed-torque"])
def test_export_at_n9_compiles_strict_in_both_precisions_and_example_equals_runtime(arm5, kind, tmp_path):
    from aerogs_cli.flight import CDesign, CFlightController
    from aerogs_cli.flight.example import example_input
    from aerogs_cli.flight.export import export_tables
    from aerogs_cli.flight.tables import law_tables
    from aerogs_cli.laws.base import ComputedTorque

    _, af = arm5
    lt = _synthetic(af) if kind == "scheduled" else law_tables(ComputedTorque(af, WN), af, saturation=True, T=0.02,
                                                                 dt=1 / 400)  # fmt: skip
    out = export_tables(lt, tmp_path / "export")
    assert out.capacities["AEROGS_N"] == N and out.capacities["AEROGS_NV_MAX"] == N
    header = (out.folder / "aerogs.h").read_text()
    assert "#define AEROGS_N 9" in header
    x = example_input(N)
    for precision, tol in (("double", 1e-12), ("float", 1e-4)):
        fc = CFlightController(CDesign(lt, _runtime_or_skip(precision)))
        s = fc.step(*(np.asarray(x[k]) for k in ("q", "qd", "q_des", "qd_des", "qdd_des", "payload")))
        ref = np.r_[s.rotor_thrusts, s.joint_torques]
        assert ref.shape == (11,) and np.all(np.isfinite(ref))
        got = _strict_example(out.folder, precision, tmp_path)
        assert np.max(np.abs(got - ref)) / np.max(np.abs(ref)) < tol, precision


def _missing_target() -> str | None:
    import shutil

    from aerogs_cli.flight.emulator import emulator_available

    if shutil.which("arm-none-eabi-gcc") is None:
        return "arm-none-eabi-gcc not installed (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi)"
    return emulator_available()


@pytest.mark.skipif(_missing_target() is not None, reason=f"Cortex-M7 target: {_missing_target()}")
@pytest.mark.parametrize("kind", ["scheduled", "computed-torque"])
def test_target_at_n9_steps_like_x86(arm5, kind, tmp_path):
    from aerogs_cli.flight.export import export_tables
    from aerogs_cli.flight.tables import law_tables
    from aerogs_cli.flight.target import build_target
    from aerogs_cli.flight.target_check import TOLERANCE, check_target
    from aerogs_cli.laws.base import ComputedTorque

    _, af = arm5
    lt = _synthetic(af) if kind == "scheduled" else law_tables(ComputedTorque(af, WN), af, saturation=True, T=0.02,
                                                                 dt=1 / 400)  # fmt: skip
    out = export_tables(lt, tmp_path / "export").folder
    x = np.concatenate(_states(np.random.default_rng(6), 8), axis=1)
    for precision in ("float", "double"):
        build = build_target(out, out / "cortex-m7", precision)
        assert build.n == N and build.n_rotors == 6 and build.n_inputs == 5 * N + 4
        run = check_target(build, out, x, mode="sequence")
        assert run.max_error <= TOLERANCE[precision] and run.cluster_mismatches == 0
        assert np.all(run.instructions > 1000) and run.stack.max() <= build.static_stack
        assert (run.lookup > 0).all() == (kind == "scheduled")
