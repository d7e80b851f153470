"""The compiled closed loop on a URDF airframe (Borinot: 2-DOF arm, six rotors) against a
Pinocchio-integrated loop with the same controller.

The compiled loop runs the C law (exact computed torque over the model tables: CRBA and
RNEA), the C actuation (six rotors, minimum-norm allocation, saturation) and the C plant
(RK4 on ABA over the tables). The reference loop is written here in Python, step for step
the loop of ``simulation.simulate_batch`` (noise, delay, velocity filter, zero-order hold),
with Pinocchio's own model of the URDF (composite root ``[PZ, RZ, RY, RX]``) for the law's
M and N and the plant's ``aba``: independent of the tables and of the C code.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from aerogs_cli.airframe.base import rk4
from aerogs_cli.core.config import PayloadEvent, ScenarioConfig, SineRef, load_config
from aerogs_cli.core.errors import CompilerError

from .conftest import QUICK

URDF = Path(__file__).parent / "data" / "borinot_flying_arm_2.urdf"
GRASP = "flying_arm_2__ee"
PERM = np.array([0, 3, 2, 1, 4, 5])  # project <-> pinocchio order of the held root (an involution)
WN = 12.0
# Borinot's six rotors (radius 0.185 m), spins and torque ratio of its published Gazebo model
_ANG = np.deg2rad([-90.0, 90.0, 30.0, 210.0, -30.0, 150.0])
POS = 0.185 * np.column_stack([np.cos(_ANG), np.sin(_ANG)])
SPIN = np.array([-1.0, 1.0, -1.0, 1.0, 1.0, -1.0])
K_TORQUE, THRUST_MAX, JOINT_MAX = 0.016894178436859097, 19.23, 2.5


def _allocation():
    A = np.vstack([np.ones(6), POS[:, 1], -POS[:, 0], -SPIN * K_TORQUE])
    return A, np.linalg.pinv(A)


def _pinocchio():
    root = pin.JointModelComposite(pin.JointModelPZ())
    for j in (pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()):
        root.addJoint(j)
    m = pin.buildModelFromUrdf(str(URDF), root)
    f = m.frames[m.getFrameId(GRASP)]
    return m, int(f.parentJoint), f.placement


class _Reference:
    """Pinocchio model of the airframe with a settable cuboid payload (project order in and out)."""

    def __init__(self):
        self.m, self.joint, self.place = _pinocchio()
        self.d = self.m.createData()
        self.base = self.m.inertias[self.joint].copy()
        self.payload = None

    def set_payload(self, p):
        if self.payload is not None and np.array_equal(p, self.payload):
            return
        mp, a, b, c = p
        R = self.place.rotation
        D = (mp / 12.0) * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        self.m.inertias[self.joint] = self.base + pin.Inertia(mp, self.place.translation.copy(), R @ D @ R.T)
        self.payload = np.array(p, float)

    def mass_bias(self, q, qd):
        qp, vp = q[PERM], qd[PERM]
        M = pin.crba(self.m, self.d, qp)
        M = np.triu(M) + np.triu(M, 1).T
        return M[np.ix_(PERM, PERM)], pin.nonLinearEffects(self.m, self.d, qp, vp)[PERM]

    def gravity(self, q):
        return pin.computeGeneralizedGravity(self.m, self.d, q[PERM])[PERM]

    def aba(self, q, qd, tau):
        return pin.aba(self.m, self.d, q[PERM], qd[PERM], tau[PERM])[PERM]


def _B(q, u):
    from aerogs_cli.airframe import generalized_force

    return generalized_force(q[None], u[None])[0]


def _reference_loop(inp, sim, alpha, kp, kd):
    """simulate_batch's loop, one scenario, computed torque, Pinocchio law and plant."""
    from aerogs_cli.airframe import inputs_from_force

    A, P = _allocation()
    law, plant = _Reference(), _Reference()
    x, v = inp.x_q[0].copy(), inp.x_qd[0].copy()
    n, h = inp.n, inp.h
    log_q, log_u = np.zeros((n, 6)), np.zeros((n, 6))
    hist, qf = [], None
    for i in range(n):
        log_q[i] = x
        hist.append((x + inp.noise_q[0, i], v + inp.noise_qd[0, i]))
        mq, mqd = hist[max(0, i - sim.delay_steps)]
        qf = mqd.copy() if qf is None else qf + alpha * (mqd - qf)
        law.set_payload(inp.pay_decl[0, i])
        M, N = law.mass_bias(mq, qf)
        Q = M @ (inp.qdd_des[0, i] + kd * (inp.qd_des[0, i] - qf) + kp * (inp.q_des[0, i] - mq)) + N
        u = inputs_from_force(mq[None], Q[None])[0]
        thrust = np.clip(P @ u[:4], 0.0, THRUST_MAX)
        u = np.r_[A @ thrust, np.clip(u[4:], -JOINT_MAX, JOINT_MAX)]
        log_u[i] = u
        plant.set_payload(inp.pay_true[0, i])

        def acc(xq, xv):
            return plant.aba(xq, xv, _B(xq, u) + inp.dist[i])

        x, v = rk4(acc, x, v, h, inp.sub)
    return log_q, log_u


def test_compiled_loop_on_urdf_airframe_equals_pinocchio_loop():
    from aerogs_cli.flight import CDesign
    from aerogs_cli.flight.closed_loop import simulate_compiled
    from aerogs_cli.flight.model_tables import tables_from_pinocchio
    from aerogs_cli.flight.tables import filter_alpha, law_tables
    from aerogs_cli.laws.base import ComputedTorque
    from aerogs_cli.simulation.simulator import batch_inputs

    cfg = load_config(QUICK)
    ff = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    f = ff.frames[ff.getFrameId(GRASP)]
    tables = tables_from_pinocchio(ff, payload_joint=int(f.parentJoint), payload_placement=f.placement)
    law = ComputedTorque(cfg.model, WN)
    dt = 1.0 / cfg.simulate.control_rate
    A, P = _allocation()
    lt = law_tables(law, cfg.model, saturation=True, T=cfg.tune.T, dt=dt, model_tables=tables)
    lt = dataclasses.replace(lt, alloc=A, alloc_inv=P, thrust_min=0.0, thrust_max=THRUST_MAX, joint_torque_max=JOINT_MAX)
    try:
        design = CDesign(lt)
    except CompilerError as exc:
        pytest.skip(f"no C runtime: {exc}")
    sc = ScenarioConfig(duration=3.0, eps1=SineRef(amplitude=0.45, frequency=1.0),
                        eps2=SineRef(amplitude=0.45, frequency=1.0),
                        payload=(PayloadEvent(t=0.0, mass=0.05, dims=(0.03, 0.03, 0.03)),
                                 PayloadEvent(t=1.0, mass=0.2, dims=(0.08, 0.08, 0.08)),
                                 PayloadEvent(t=2.0, mass=0.0, dims=(0.0, 0.0, 0.0))))  # fmt: skip
    sim = cfg.simulate.model_copy(update={"engine": "compiled", "noise_q": 1e-3, "noise_qd": 1e-2, "delay_steps": 1})
    inp = batch_inputs([sc], sim, [5])
    res = simulate_compiled(cfg.model, law, inp, sim, k=1, T=cfg.tune.T, design=design)[0]
    assert hasattr(res, "q"), res
    ref_q, ref_u = _reference_loop(inp, sim, filter_alpha(cfg.tune.T, dt), law.kp, law.kd)
    err = np.max(np.abs(res.q - ref_q))
    assert err <= 1e-10, err
    assert np.max(np.abs(res.u - ref_u)) / np.max(np.abs(ref_u)) <= 1e-10
    assert res.rotor_thrust.shape == (inp.n, 6)
    # the flight is a real one: the arm follows its sine, the payload switches move the vehicle
    assert np.max(np.abs(res.q[:, 4])) > 0.4 and np.max(np.abs(res.q[:, 0] - 1.0)) > 1e-4


@pytest.fixture(scope="module")
def quick_law(tmp_path_factory):
    """The quick design's scheduled law (gravity online) as tables."""
    from aerogs_cli.flight import law_tables, read_design_artifacts
    from aerogs_cli.design.folder import design_of

    from .helpers import invoke

    folder = tmp_path_factory.mktemp("design-quick-rbd")
    invoke("run", "-c", QUICK, "--artifacts", folder, "--until", "tune", "--keep-going")
    cfg = load_config(QUICK)
    arts = read_design_artifacts(folder)
    bc = design_of(**arts).controller("scheduled", cfg)
    return cfg, bc, law_tables(bc.controller, cfg.model, saturation=True, T=cfg.tune.T,
                               dt=1 / cfg.simulate.control_rate, samples_schedule=arts["samples"]["schedule"],
                               labels=arts["clusters"]["labels"])  # fmt: skip


@pytest.mark.parametrize("precision", ["double", "float"])
def test_export_with_model_tables_and_six_rotors_compiles_and_equals_the_runtime(quick_law, tmp_path, precision):
    """A scheduled law with gravity online from the Borinot tables (RNEA) and six rotors:
    the exported folder compiles with -std=c99 -pedantic -Werror and example.c's thrusts and
    joint torques equal the runtime library's step (double: 1e-12, float: 1e-4 relative)."""
    import subprocess

    from aerogs_cli.flight import CDesign, CFlightController, load_runtime
    from aerogs_cli.core.toolchain import compiler
    from aerogs_cli.flight.example import EXAMPLE_INPUT
    from aerogs_cli.flight.export import export_tables
    from aerogs_cli.flight.model_tables import tables_from_pinocchio

    cfg, bc, lt = quick_law
    assert lt.gravity_online
    ff = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    f = ff.frames[ff.getFrameId(GRASP)]
    tables = tables_from_pinocchio(ff, payload_joint=int(f.parentJoint), payload_placement=f.placement)
    A, P = _allocation()
    lt = dataclasses.replace(lt, alloc=A, alloc_inv=P, thrust_max=THRUST_MAX, joint_torque_max=JOINT_MAX, model=tables)
    out = export_tables(lt, tmp_path / "export")
    assert out.capacities["AEROGS_ROTORS_MAX"] == 6 and out.capacities["AEROGS_NV_MAX"] == 6
    try:
        # the runtime of the same precision: at this state the two nearest clusters are
        # nearly tied, and float and double rank them differently (with the certified cap
        # the nearest carries most of the weight, so the commands then differ by newtons)
        fc = CFlightController(CDesign(lt, load_runtime(precision)))
        cc = compiler()
    except CompilerError as exc:
        pytest.skip(f"no C compiler: {exc}")
    s = fc.step(*(np.asarray(EXAMPLE_INPUT[k]) for k in ("q", "qd", "q_des", "qd_des", "qdd_des", "payload")))
    ref = np.r_[s.rotor_thrusts, s.joint_torques]
    # (the Borinot tables' gravity differs from the paper's by far more than the tolerance)
    flags = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2"] + (["-DAEROGS_FLOAT"] if precision == "float" else [])
    exe = tmp_path / "example"
    d = out.folder
    subprocess.run([*cc, *flags, "-o", str(exe), str(d / "example.c"), str(d / "aerogs.c"), "-lm"], check=True,
                   capture_output=True, text=True)  # fmt: skip
    first = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()[0].split()
    got = np.array([float(v) for v in first[3:9] + first[10:12]])
    tol = 1e-12 if precision == "double" else 1e-4
    assert np.max(np.abs(got - ref)) / np.max(np.abs(ref)) < tol


def test_c_law_with_urdf_gravity_equals_python_law(quick_law):
    """The scheduled law with gravity online on the Borinot airframe: the C law (RNEA over the
    tables) against the Python law, whose blend is the quick design's and whose gravity is
    Pinocchio's on the URDF (the Python law's paper gravity swapped for it), 1e-12 relative."""
    from aerogs_cli.airframe.pinocchio_plant import PinocchioPlant
    from aerogs_cli.flight import CDesign, CompiledLaw
    from aerogs_cli.flight.model_tables import tables_from_pinocchio

    from .test_compiled import _boundary_tie, _trajectory_states

    cfg, bc, lt = quick_law
    ff = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    f = ff.frames[ff.getFrameId(GRASP)]
    tables = tables_from_pinocchio(ff, payload_joint=int(f.parentJoint), payload_placement=f.placement)
    x = _trajectory_states(cfg, n=400, seed=2)
    keep = ~_boundary_tie(bc.controller.lookup, x)
    x = [a[keep] for a in x]
    q, pay = x[0], x[5]
    got = CompiledLaw(CDesign(dataclasses.replace(lt, model=tables))).batch(*x)
    ref = bc.controller.batch(*x)
    paper, urdf = PinocchioPlant(cfg.model), _Reference()
    swap = np.zeros_like(ref.Q)
    for i in range(len(q)):
        paper.set_payload(pay[i])
        urdf.set_payload(pay[i])
        swap[i] = urdf.gravity(q[i]) - paper.gravity(q[i])
    assert np.max(np.abs(swap)) > 1.0  # the two airframes' gravity differ: the swap is seen
    np.testing.assert_array_equal(got.clusters, ref.clusters)
    Q = ref.Q + swap
    assert np.max(np.abs(got.Q - Q)) / np.max(np.abs(Q)) <= 1e-12


class _UrdfAirframeStandIn:
    """The parts of the URDF airframe interface (issue 20's UrdfAirframe: ``kind``, ``n``,
    ``arm_joints``, ``config.grasp_frame`` / ``grasp_offset``, ``free_flyer()``,
    ``set_payload()``, ``rotors``, ``joint_torque_max``) that the C runtime reads, over the
    Borinot URDF; until that class is in this branch."""

    kind = "urdf"

    def __init__(self, arm_joints=None, torque=(JOINT_MAX, JOINT_MAX), thrust_max=THRUST_MAX):
        from types import SimpleNamespace

        self.model = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        names = [self.model.names[j] for j in range(2, self.model.njoints)]
        self.arm_joints = tuple(arm_joints or names)
        self.n = 4 + len(self.arm_joints)
        self.config = SimpleNamespace(grasp_frame=GRASP, grasp_offset=(0.0, 0.0, 0.02))
        f = self.model.frames[self.model.getFrameId(GRASP)]
        self._joint, self._base = int(f.parentJoint), self.model.inertias[int(f.parentJoint)].copy()
        self._place = f.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.02]))
        A, P = _allocation()
        self.rotors = SimpleNamespace(count=6, allocation_matrix=lambda: A, allocation_pinv=lambda: P,
                                      thrust_min=np.zeros(6), thrust_max=np.r_[np.full(5, THRUST_MAX), thrust_max])  # fmt: skip
        self.joint_torque_max = np.asarray(torque, float)

    def set_payload(self, p):
        mp, a, b, c = p
        D = (mp / 12.0) * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        R = self._place.rotation
        self.model.inertias[self._joint] = self._base + pin.Inertia(mp, self._place.translation.copy(), R @ D @ R.T)

    def free_flyer(self):
        return self.model, self.data


def test_airframe_hook_gives_tables_rotors_and_refuses_what_the_c_law_cannot_fly():
    from aerogs_cli.core.errors import InputError
    from aerogs_cli.flight.model_tables import tables_from_pinocchio
    from aerogs_cli.flight.tables import law_tables
    from aerogs_cli.laws.base import ComputedTorque

    cfg = load_config(QUICK)
    af = _UrdfAirframeStandIn()
    af.set_payload(np.array([0.3, 0.1, 0.1, 0.1]))  # the tables hold the empty vehicle whatever was set
    lt = law_tables(ComputedTorque(cfg.model, WN), af, saturation=True, T=0.01, dt=0.002)
    ff = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    f = ff.frames[ff.getFrameId(GRASP)]
    want = tables_from_pinocchio(ff, payload_joint=int(f.parentJoint),
                                 payload_placement=f.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.02])))  # fmt: skip
    for name in ("parent", "kind", "axis", "q_index", "rotation", "translation", "mass", "com", "payload_translation"):
        np.testing.assert_allclose(getattr(lt.model, name), getattr(want, name), rtol=0, atol=1e-15)
    np.testing.assert_allclose(lt.model.inertia, want.inertia, rtol=0, atol=1e-15)
    assert lt.n_rotors == 6 and lt.thrust_max == THRUST_MAX and lt.joint_torque_max == JOINT_MAX
    # arm joints listed in the other order: the coordinates follow the names
    names = af.arm_joints
    swapped = law_tables(ComputedTorque(cfg.model, WN), _UrdfAirframeStandIn(arm_joints=names[::-1]), saturation=True,
                         T=0.01, dt=0.002)  # fmt: skip
    assert list(swapped.model.q_index) == [0, 3, 2, 1, 5, 4]
    with pytest.raises(InputError, match="one thrust_max for all"):
        law_tables(ComputedTorque(cfg.model, WN), _UrdfAirframeStandIn(thrust_max=10.0), saturation=True, T=0.01, dt=0.002)
    per_joint = law_tables(ComputedTorque(cfg.model, WN), _UrdfAirframeStandIn(torque=(2.5, 1.0)), saturation=True,
                           T=0.01, dt=0.002)  # fmt: skip
    assert per_joint.joint_torque_max == 2.5 and list(per_joint.joint_torque_limits) == [2.5, 1.0]
    assert lt.joint_torque_limits is None  # one limit for all: the scalar
    with pytest.raises(InputError, match="joint torque limits must be positive"):
        law_tables(ComputedTorque(cfg.model, WN), _UrdfAirframeStandIn(torque=(2.5, 0.0)), saturation=True, T=0.01, dt=0.002)
    with pytest.raises(InputError, match="neither arm joints nor locked"):
        law_tables(ComputedTorque(cfg.model, WN), _UrdfAirframeStandIn(arm_joints=names[:1], torque=(JOINT_MAX,)),
                   saturation=True, T=0.01, dt=0.002)  # fmt: skip
    with pytest.raises(InputError, match="one joint torque limit per arm joint"):
        law_tables(ComputedTorque(cfg.model, WN), _UrdfAirframeStandIn(arm_joints=names[:1]), saturation=True, T=0.01,
                   dt=0.002)  # fmt: skip
    armless = _UrdfAirframeStandIn()
    armless.n = 4
    with pytest.raises(InputError, match="at least one arm joint, this one has 0"):
        law_tables(ComputedTorque(cfg.model, WN), armless, saturation=True, T=0.01, dt=0.002)


def test_compiled_engine_flies_the_borinot_airframe_like_the_python_engine():
    """configs/borinot.toml (issue 20's URDF airframe, six rotors): `simulate` with the
    compiled engine (tables: CRBA + RNEA in the law, ABA in the plant) against the Python
    engine (Pinocchio's composite-root plant, the airframe's free-flyer dynamics in the law),
    exact computed torque on the config's 3 s scenario with noise and delay."""
    from aerogs_cli.airframe import airframe
    from aerogs_cli.flight.airframe_tables import airframe_model_tables
    from aerogs_cli.core.registry import CONTROLLERS
    from aerogs_cli.simulation import simulate

    from .conftest import ROOT

    cfg = load_config(ROOT / "configs" / "borinot.toml")
    af = airframe(cfg)
    assert af.kind == "urdf" and af.rotors.count == 6
    # the tables of the real airframe against its own (free-flyer) dynamics
    c_tables = airframe_model_tables(af)
    from aerogs_cli.flight.rbd import CModel

    try:
        cm = CModel(c_tables)
    except CompilerError as exc:
        pytest.skip(f"no C runtime: {exc}")
    rng = np.random.default_rng(8)
    for _ in range(10):
        q, qd = rng.uniform(-1, 1, 6), rng.normal(size=6)
        pay = np.r_[rng.uniform(0, 0.2), rng.uniform(0.03, 0.08, 3)]
        M = af.mass_matrix(q, pay)[0]
        assert np.max(np.abs(cm.mass_matrix(q, pay) - M)) / np.max(np.abs(M)) <= 1e-12
        N = af.bias_forces(q, qd, pay)[0]
        assert np.max(np.abs(cm.bias_forces(q, qd, pay) - N)) / np.max(np.abs(N)) <= 1e-12
    bc = CONTROLLERS["computed-torque"](None, cfg)  # needs no design
    runs = {}
    for engine in ("python", "compiled"):
        sim = cfg.simulate.model_copy(update={"engine": engine, "noise_q": 1e-3, "noise_qd": 1e-2, "delay_steps": 1})
        runs[engine] = simulate(af, bc.controller, cfg.scenario, sim, k=1, T=cfg.tune.T)
    a, b = runs["compiled"], runs["python"]
    assert a.rotor_thrust.shape[1] == 6
    assert np.max(np.abs(a.q - b.q)) <= 1e-10
    assert np.max(np.abs(a.u - b.u)) / np.max(np.abs(b.u)) <= 1e-10
    np.testing.assert_array_equal(a.saturated, b.saturated)


@pytest.fixture(scope="module")
def borinot_design(tmp_path_factory):
    """configs/borinot.toml's design up to tune (its sizes are the quick config's)."""
    from .conftest import ROOT
    from .helpers import invoke

    folder = tmp_path_factory.mktemp("design-borinot")
    res = invoke("run", "-c", ROOT / "configs" / "borinot.toml", "--artifacts", folder, "--until", "tune", "--keep-going")
    assert (folder / "gains.h5").exists(), res.output
    return folder


def test_urdf_design_c_law_and_compiled_loop_equal_python(borinot_design):
    """The Borinot design's scheduled law (gravity online): C (tables, six rotors) against
    Python on states near its scenario, Q to 1e-12 relative; the compiled loop against the
    Python loop (Pinocchio plant) on its scenario, q to 1e-10."""
    from aerogs_cli.airframe import airframe
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.flight import CompiledLaw, read_design_artifacts
    from aerogs_cli.flight.closed_loop import c_design_for
    from aerogs_cli.simulation import reference, simulate
    from aerogs_cli.simulation.scenario import payload_at

    from .conftest import ROOT

    cfg = load_config(ROOT / "configs" / "borinot.toml")
    af = airframe(cfg)
    bc = design_of(**read_design_artifacts(borinot_design)).controller("scheduled", cfg)
    assert bc.controller.design.gravity_online
    try:
        d = c_design_for(bc.controller, af, saturation=True, T=bc.T, dt=1.0 / cfg.simulate.control_rate)
    except CompilerError as exc:
        pytest.skip(f"no C runtime: {exc}")
    assert d.tables.model is not None and d.tables.n_rotors == 6
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, cfg.scenario.duration, 500))
    q_des, qd_des, qdd_des = reference(cfg.scenario, t)
    x = (q_des + rng.normal(size=q_des.shape) * 0.02, qd_des + rng.normal(size=q_des.shape) * 0.2, q_des, qd_des,
         qdd_des, payload_at(cfg.scenario, t))  # fmt: skip
    got, ref = CompiledLaw(d).batch(*x), bc.controller.batch(*x)
    same = (np.sort(got.clusters, axis=1) == np.sort(ref.clusters, axis=1)).all(axis=1)
    assert same.mean() > 0.99  # a row may differ only at an exact tie
    assert np.max(np.abs(got.Q[same] - ref.Q[same])) / np.max(np.abs(ref.Q[same])) <= 1e-12
    runs = {e: simulate(af, bc.controller, cfg.scenario, cfg.simulate.model_copy(update={"engine": e}), k=max(bc.k, 1),
                        T=bc.T) for e in ("python", "compiled")}  # fmt: skip
    a, b = runs["compiled"], runs["python"]
    assert np.max(np.abs(a.q - b.q)) <= 1e-10
    np.testing.assert_array_equal(np.sort(a.neighbors, axis=1), np.sort(b.neighbors, axis=1))
