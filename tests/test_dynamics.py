"""Tests of the rigid-body model: generated equations of motion, Pinocchio plant, inputs.

Three independent descriptions of the same system are compared: the symbolic
Euler-Lagrange derivation (``tools/generate_dynamics.py`` -> ``_generated.py``), the
Pinocchio model (``PinocchioPlant``) and, for M, forward kinematics written afresh in
this file with homogeneous transforms and finite-difference Jacobians.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from aerogs_cli.core.config import ModelConfig
from aerogs_cli.core.errors import InputError
from aerogs_cli.airframe import (
    PinocchioPlant,
    allocation_matrix,
    bias_forces,
    coriolis_matrix,
    forward_dynamics,
    gravity,
    input_matrix,
    input_matrix_inverse,
    kinetic_energy,
    mass_matrix,
    potential_energy,
    rotor_thrusts,
    saturated,
)
from aerogs_cli.airframe import _generated as gen

ROOT = Path(__file__).resolve().parent.parent

# The default (paper) model has r0 on the body z axis and Ix = Iy; the second model
# breaks those symmetries so that every term of the equations is exercised.
MODELS = {
    "default": ModelConfig(),
    "asymmetric": ModelConfig(r0=(0.04, -0.03, -0.1), inertia_uav=(0.07, 0.085, 0.12),
                              link1_length=0.25, link2_mass=0.5),
}


@pytest.fixture(params=sorted(MODELS))
def model(request):
    return MODELS[request.param]


def random_states(rng, n, att=1.2):
    """q, qd (n, 6) and payloads (n, 4); |phi|, |theta| < att; some empty grippers."""
    q = np.column_stack([
        rng.uniform(-5, 5, n),
        rng.uniform(-att, att, n),
        rng.uniform(-att, att, n),
        rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-np.pi, np.pi, n),
    ])
    qd = rng.normal(0.0, 1.5, (n, 6))
    payload = np.column_stack([rng.uniform(0, 1.5, n), rng.uniform(0, 0.8, (n, 3))])
    payload[::7, 0] = 0.0  # empty gripper
    return q, qd, payload


def rel_err(x, ref):
    """Max-norm error of x relative to the max-norm of ref, per leading index."""
    x = np.asarray(x).reshape(len(x), -1)
    ref = np.asarray(ref).reshape(len(ref), -1)
    return np.max(np.abs(x - ref), axis=1) / np.max(np.abs(ref), axis=1)


# ---------------------------------------------------------------------------
# independent forward kinematics (homogeneous transforms)


def _rot(axis, a):
    c, s = math.cos(a), math.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _hom(rot=None, trans=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    if rot is not None:
        T[:3, :3] = rot
    T[:3, 3] = trans
    return T


def bodies_fk(m: ModelConfig, q, payload):
    """[(mass, CoM position in world, world rotation of the body, inertia in body)]."""
    z, phi, theta, psi, e1, e2 = q
    mp, a, b, c = payload
    T_B = (_hom(trans=(0, 0, z)) @ _hom(_rot("z", psi)) @ _hom(_rot("y", theta))
           @ _hom(_rot("x", phi)))
    T_1 = T_B @ _hom(trans=m.r0) @ _hom(_rot("y", e1))
    T_2 = T_1 @ _hom(trans=(0, 0, -m.link1_length)) @ _hom(_rot("y", e2))

    def point(T, zloc):
        return (T @ np.array([0.0, 0.0, zloc, 1.0]))[:3]

    rod = lambda mass, length: np.diag([mass * length**2 / 12] * 2 + [0.0])  # noqa: E731
    return [
        (m.m_uav, T_B[:3, 3], T_B[:3, :3], np.diag(m.inertia_uav)),
        (m.link1_mass, point(T_1, -m.link1_length / 2), T_1[:3, :3],
         rod(m.link1_mass, m.link1_length)),
        (m.link2_mass, point(T_2, -m.link2_length / 2), T_2[:3, :3],
         rod(m.link2_mass, m.link2_length)),
        (mp, point(T_2, -m.link2_length), T_2[:3, :3],
         mp / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])),
    ]


def mass_matrix_fd(m: ModelConfig, q, payload, h=1e-6):
    """sum_b m Jv^T Jv + Jw^T (R I R^T) Jw with central-difference Jacobians."""
    base = bodies_fk(m, q, payload)
    nb = len(base)
    Jv = np.zeros((nb, 3, 6))
    Jw = np.zeros((nb, 3, 6))
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        plus, minus = bodies_fk(m, q + dq, payload), bodies_fk(m, q - dq, payload)
        for i in range(nb):
            Jv[i, :, j] = (plus[i][1] - minus[i][1]) / (2 * h)
            Om = (plus[i][2] - minus[i][2]) / (2 * h) @ base[i][2].T  # skew(w) in world
            Jw[i, :, j] = [Om[2, 1], Om[0, 2], Om[1, 0]]
    M = np.zeros((6, 6))
    for i, (mass, _, R, inertia) in enumerate(base):
        M += mass * Jv[i].T @ Jv[i] + Jw[i].T @ (R @ inertia @ R.T) @ Jw[i]
    return M


# ---------------------------------------------------------------------------
# mass matrix


def test_mass_matrix_symmetric_positive_definite(model):
    rng = np.random.default_rng(1)
    q, _, payload = random_states(rng, 200)
    M = mass_matrix(model, q, payload)
    assert M.shape == (200, 6, 6)
    np.testing.assert_array_equal(M, np.swapaxes(M, 1, 2))
    eig = np.linalg.eigvalsh(M)
    assert np.all(eig > 1e-6 * eig[:, -1:]), eig.min()


def test_mass_matrix_independent_of_z_and_psi(model):
    rng = np.random.default_rng(2)
    q, _, payload = random_states(rng, 50)
    M = mass_matrix(model, q, payload)
    q2 = q.copy()
    q2[:, 0] = rng.uniform(-100, 100, 50)
    q2[:, 3] = rng.uniform(-np.pi, np.pi, 50)
    np.testing.assert_allclose(mass_matrix(model, q2, payload), M, rtol=0, atol=1e-14)
    # ... but it does depend on each of phi, theta, eps1, eps2
    for k in (1, 2, 4, 5):
        q3 = q.copy()
        q3[:, k] += 0.3
        assert np.all(rel_err(mass_matrix(model, q3, payload), M) > 1e-6)


def test_mass_matrix_matches_finite_difference_kinematics(model):
    rng = np.random.default_rng(3)
    q, _, payload = random_states(rng, 15)
    M = mass_matrix(model, q, payload)
    ref = np.array([mass_matrix_fd(model, q[i], payload[i]) for i in range(15)])
    assert np.all(rel_err(M, ref) < 1e-6), rel_err(M, ref).max()


def test_kinetic_energy_is_quadratic_form(model):
    rng = np.random.default_rng(4)
    q, qd, payload = random_states(rng, 20)
    M = np.array([mass_matrix_fd(model, q[i], payload[i]) for i in range(20)])
    T_ref = 0.5 * np.einsum("ni,nij,nj->n", qd, M, qd)
    np.testing.assert_allclose(kinetic_energy(model, q, qd, payload), T_ref, rtol=1e-6)


# ---------------------------------------------------------------------------
# against Pinocchio


def test_generated_dynamics_match_pinocchio(model):
    rng = np.random.default_rng(5)
    n = 60
    q, qd, payload = random_states(rng, n)
    Q = rng.normal(0.0, 5.0, (n, 6))
    M = mass_matrix(model, q, payload)
    N = bias_forces(model, q, qd, payload)
    G = gravity(model, q, payload)
    qdd = forward_dynamics(model, q, qd, payload, Q)
    plant = PinocchioPlant(model)
    for i in range(n):
        plant.set_payload(payload[i])
        assert rel_err(M[i:i + 1], plant.mass_matrix(q[i])[None])[0] < 1e-10
        assert rel_err(N[i:i + 1], plant.bias_forces(q[i], qd[i])[None])[0] < 1e-10
        assert rel_err(G[i:i + 1], plant.gravity(q[i])[None])[0] < 1e-10
        ref = plant.forward_dynamics(q[i], qd[i], Q[i])
        assert rel_err(qdd[i:i + 1], ref[None])[0] < 1e-9
        np.testing.assert_allclose(plant.mass_matrix(q[i]) @ ref + plant.bias_forces(q[i], qd[i]),
                                   Q[i], rtol=0, atol=1e-9 * np.abs(Q[i]).max())


def test_pinocchio_payload_update_is_not_cumulative():
    model = MODELS["asymmetric"]
    plant = PinocchioPlant(model)
    q = np.array([0.0, 0.2, -0.3, 0.1, 0.5, -0.4])
    empty = plant.mass_matrix(q)
    plant.set_payload([1.0, 0.2, 0.3, 0.4])
    loaded = plant.mass_matrix(q)
    plant.set_payload([1.0, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(plant.mass_matrix(q), loaded)
    plant.set_payload([0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(plant.mass_matrix(q), empty, rtol=1e-14, atol=1e-15)
    assert not np.allclose(loaded, empty)
    with pytest.raises(InputError):
        plant.set_payload([-1.0, 0, 0, 0])
    with pytest.raises(InputError):
        plant.forward_dynamics(np.zeros(5), np.zeros(6), np.zeros(6))


# ---------------------------------------------------------------------------
# structure of C and N


def test_bias_forces_equal_coriolis_times_rates_plus_gravity(model):
    rng = np.random.default_rng(6)
    q, qd, payload = random_states(rng, 100)
    C = coriolis_matrix(model, q, qd, payload)
    N = bias_forces(model, q, qd, payload)
    G = gravity(model, q, payload)
    ref = np.einsum("nij,nj->ni", C, qd) + G
    assert np.all(rel_err(N, ref) < 1e-12)
    # the velocity part is not negligible in these states (N, N m)
    assert np.all(np.abs(N - G).max(axis=1) > 1e-3)


def test_mdot_minus_2c_is_skew_symmetric(model):
    rng = np.random.default_rng(7)
    q, qd, payload = random_states(rng, 50)
    h = 1e-6
    Mdot = (mass_matrix(model, q + h * qd, payload)
            - mass_matrix(model, q - h * qd, payload)) / (2 * h)
    S = Mdot - 2 * coriolis_matrix(model, q, qd, payload)
    scale = np.abs(Mdot).max(axis=(1, 2))
    sym = np.abs(S + np.swapaxes(S, 1, 2)).max(axis=(1, 2))
    assert np.all(sym < 1e-6 * scale), (sym / scale).max()
    assert np.all(np.abs(S).max(axis=(1, 2)) > 1e-3 * scale)  # S itself is not ~0


def test_gravity_is_gradient_of_potential(model):
    rng = np.random.default_rng(8)
    q, _, payload = random_states(rng, 30)
    h = 1e-6
    G_fd = np.empty((30, 6))
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        G_fd[:, k] = (potential_energy(model, q + dq, payload)
                      - potential_energy(model, q - dq, payload)) / (2 * h)
    assert np.all(rel_err(gravity(model, q, payload), G_fd) < 1e-7)
    # V is the weight times the CoM heights of the independent kinematics
    V_ref = [model.g * sum(m * p[2] for m, p, _, _ in bodies_fk(model, q[i], payload[i]))
             for i in range(30)]
    np.testing.assert_allclose(potential_energy(model, q, payload), V_ref, rtol=1e-12)


def test_hover_gravity_on_z_is_total_weight(model):
    rng = np.random.default_rng(9)
    n = 40
    q, _, payload = random_states(rng, n)
    q[:, 1:3] = 0.0  # hover attitude; arm angles, z and psi stay random
    G = gravity(model, q, payload)
    N0 = bias_forces(model, q, np.zeros(6), payload)
    weight = (model.m_uav + model.link1_mass + model.link2_mass + payload[:, 0]) * model.g
    np.testing.assert_allclose(G[:, 0], weight, rtol=1e-13)
    np.testing.assert_allclose(N0, G, rtol=1e-13, atol=1e-13)
    # G_z does not depend on the arm angles, whatever the attitude
    q_tilted, _, _ = random_states(rng, n)
    for qq in (q, q_tilted):
        q2 = qq.copy()
        q2[:, 4:] = rng.uniform(-np.pi, np.pi, (n, 2))
        np.testing.assert_allclose(gravity(model, q2, payload)[:, 0],
                                   gravity(model, qq, payload)[:, 0], rtol=1e-13)
    # the arm angles do move the other gravity components (the test above can fail)
    assert not np.allclose(gravity(model, q2, payload)[:, 4], gravity(model, qq, payload)[:, 4])


# ---------------------------------------------------------------------------
# energy conservation


def _params(m: ModelConfig, p):
    return (m.m_uav, *m.inertia_uav, *m.r0, m.link1_length, m.link1_mass,
            m.link2_length, m.link2_mass, m.g, *(float(v) for v in p))


def _integrate_energy(model, q0, qd0, payload, t_end, dt, damping_error=0.0):
    """RK4 of M qdd = -N with the generated functions (scalar arguments, one state).

    ``damping_error`` scales the velocity part of N by (1 - damping_error), a deliberate
    bug for the negative control.  Returns (max |E(t) - E(0)|, min cos(theta), E(0)).
    """
    P = _params(model, payload)

    def rhs(x):
        q, qd = x[:6], x[6:]
        M = gen.mass_matrix(*q, *P)
        N = gen.bias_forces(*q, *qd, *P)
        if damping_error:
            G = gen.gravity(*q, *P)
            N = G + (1.0 - damping_error) * (N - G)
        return np.concatenate([qd, np.linalg.solve(M, -N)])

    def energy(x):
        q, qd = x[:6], x[6:]
        return 0.5 * qd @ gen.mass_matrix(*q, *P) @ qd + gen.potential_energy(*q, *P)

    x = np.concatenate([q0, qd0])
    E0 = energy(x)
    err, min_cth = 0.0, 1.0
    for step in range(1, int(round(t_end / dt)) + 1):
        k1 = rhs(x)
        k2 = rhs(x + 0.5 * dt * k1)
        k3 = rhs(x + 0.5 * dt * k2)
        k4 = rhs(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if step % 10 == 0:
            err = max(err, abs(energy(x) - E0))
            min_cth = min(min_cth, math.cos(x[2]))
    return err, min_cth, E0


def test_unforced_motion_conserves_energy():
    """T + V is conserved over 5 s of unforced motion (Q = 0, gravity on), RK4 dt = 1 ms.

    Energy scale: the whole system free-falls (~120 m in 5 s, T and V reach ~7 kJ), but
    that free-fall exchange is easy to get right; a scale of kJ would let a wrong
    Coriolis term pass.  So the error is taken relative to
    ``S = T(0) + (m1 + m2 + m_p) g (|r0| + L1 + L2)``: the initial kinetic energy plus
    the largest swing of the arm's potential energy about the UAV, i.e. the energy of
    the internal (attitude/arm) motion; V's reference is z = 0.  With S ~ 10-30 J,
    1e-6 relative is ~1e-5 J absolute.  A negative control (velocity terms of N off by
    1 %) must break the bound, so the test is not trivially passing.
    """
    model = MODELS["asymmetric"]
    # fixed seed: a tumbling state that stays clear of theta = +-pi/2 for 5 s
    rng = np.random.default_rng(15)
    q0 = np.array([rng.uniform(-1, 1), *rng.uniform(-0.5, 0.5, 2), rng.uniform(-3, 3),
                   *rng.uniform(-2, 2, 2)])
    qd0 = np.array([rng.normal(0, 1), *rng.normal(0, 0.3, 3), *rng.normal(0, 3, 2)])
    payload = np.array([rng.uniform(0, 1.5), *rng.uniform(0, 0.8, 3)])
    T0 = kinetic_energy(model, q0, qd0, payload)[0]
    S = T0 + ((model.link1_mass + model.link2_mass + payload[0]) * model.g
              * (np.linalg.norm(model.r0) + model.link1_length + model.link2_length))

    err, min_cth, _ = _integrate_energy(model, q0, qd0, payload, t_end=5.0, dt=1e-3)
    assert min_cth > 0.2  # the trajectory stays away from the Euler-angle singularity
    assert err < 1e-6 * S, err / S

    err_bad, _, _ = _integrate_energy(model, q0, qd0, payload, t_end=1.0, dt=1e-3,
                                      damping_error=0.01)
    assert err_bad > 100 * 1e-6 * S, err_bad / S


# ---------------------------------------------------------------------------
# inputs


def test_input_matrix_and_its_inverse():
    rng = np.random.default_rng(12)
    q, qd, _ = random_states(rng, 100)
    B = input_matrix(q)
    Binv = input_matrix_inverse(q)
    eye = np.broadcast_to(np.eye(6), B.shape)
    np.testing.assert_allclose(B @ Binv, eye, rtol=0, atol=1e-12)
    np.testing.assert_allclose(Binv @ B, eye, rtol=0, atol=1e-12)
    # virtual power: Q . qd = T_sum (R e_z . z_dot e_z) + tau_B . w_B + tau_j . eps_dot,
    # with w_B = vee(R^T R_dot) from finite differences of the rotation.
    u = rng.normal(0, 3, (100, 6))
    Q = np.einsum("nij,nj->ni", B, u)
    h = 1e-6
    for i in range(100):
        rot = lambda qq: (_rot("z", qq[3]) @ _rot("y", qq[2]) @ _rot("x", qq[1]))  # noqa: E731
        R = rot(q[i])
        Om = R.T @ (rot(q[i] + h * qd[i]) - rot(q[i] - h * qd[i])) / (2 * h)
        w_B = np.array([Om[2, 1], Om[0, 2], Om[1, 0]])
        power = u[i, 0] * R[2, 2] * qd[i, 0] + u[i, 1:4] @ w_B + u[i, 4:] @ qd[i, 4:]
        assert abs(Q[i] @ qd[i] - power) < 1e-7 * (1 + abs(power))
    with pytest.raises(InputError):
        input_matrix_inverse([0.0, 0.0, np.pi / 2, 0.0, 0.0, 0.0])


def test_allocation_matrix_geometry():
    model = MODELS["default"]
    B = allocation_matrix(model)
    # rotors of the X frame at distance arm_length, 90 degrees apart
    Lh = model.arm_length / math.sqrt(2)
    pos = np.array([[Lh, Lh, 0], [-Lh, Lh, 0], [-Lh, -Lh, 0], [Lh, -Lh, 0]])
    spin = np.array([-1, 1, -1, 1])
    for i in range(4):
        T = np.zeros(4)
        T[i] = 2.0
        wrench = B @ T
        torque = np.cross(pos[i], [0, 0, 2.0]) + [0, 0, spin[i] * model.k_psi * 2.0]
        np.testing.assert_allclose(wrench, [2.0, *torque], rtol=1e-14, atol=1e-15)


def test_allocation_round_trip(model):
    rng = np.random.default_rng(13)
    T = rng.uniform(model.thrust_min, model.thrust_max, (200, 4))
    tau_j = rng.uniform(-model.joint_torque_max, model.joint_torque_max, (200, 2))
    u = np.column_stack([T @ allocation_matrix(model).T, tau_j])
    thrusts, applied = rotor_thrusts(model, u)
    np.testing.assert_allclose(thrusts, T, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(applied, u, rtol=1e-12, atol=1e-12)
    assert not saturated(model, u).any()
    # single input keeps the batch axis
    t1, a1 = rotor_thrusts(model, u[0])
    assert t1.shape == (1, 4) and a1.shape == (1, 6)


def test_clipping_respects_limits(model):
    rng = np.random.default_rng(14)
    u = np.column_stack([rng.uniform(-50, 200, 500), rng.normal(0, 20, (500, 3)),
                         rng.normal(0, 40, (500, 2))])
    thrusts, applied = rotor_thrusts(model, u)
    assert np.all(thrusts >= model.thrust_min) and np.all(thrusts <= model.thrust_max)
    assert np.all(np.abs(applied[:, 4:]) <= model.joint_torque_max)
    np.testing.assert_allclose(applied[:, :4], thrusts @ allocation_matrix(model).T,
                               rtol=1e-12, atol=1e-12)
    flags = saturated(model, u)
    assert flags.any(axis=1).mean() > 0.5  # the test really saturates
    ok = ~flags.any(axis=1)
    np.testing.assert_allclose(applied[ok], u[ok], rtol=1e-12, atol=1e-9)
    assert np.all(np.abs(applied[flags[:, 4], 4]) == model.joint_torque_max)


# ---------------------------------------------------------------------------
# API shapes and errors


def test_shapes_and_broadcasting():
    model = MODELS["default"]
    rng = np.random.default_rng(15)
    q, qd, payload = random_states(rng, 5)
    assert mass_matrix(model, q[0], payload[0]).shape == (1, 6, 6)
    assert bias_forces(model, q[0], qd[0], payload[0]).shape == (1, 6)
    assert potential_energy(model, q[0], payload[0]).shape == (1,)
    assert kinetic_energy(model, q[0], qd[0], payload[0]).shape == (1,)
    assert forward_dynamics(model, q[0], qd[0], payload[0], np.zeros(6)).shape == (1, 6)
    assert input_matrix(q[0]).shape == (1, 6, 6)
    # one payload for a batch, one state for a batch of payloads
    M = mass_matrix(model, q, payload[0])
    np.testing.assert_allclose(M[3], mass_matrix(model, q[3], payload[0])[0], rtol=1e-14)
    M = mass_matrix(model, q[2], payload)
    assert M.shape == (5, 6, 6)
    np.testing.assert_allclose(M[4], mass_matrix(model, q[2], payload[4])[0], rtol=1e-14)
    qdd = forward_dynamics(model, q, qd, payload, np.zeros(6))
    for i in range(5):
        np.testing.assert_allclose(
            qdd[i], forward_dynamics(model, q[i], qd[i], payload[i], np.zeros(6))[0],
            rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError):
        mass_matrix(model, q[:, :5], payload)
    with pytest.raises(InputError):
        mass_matrix(model, q[:3], payload[:2])
    with pytest.raises(InputError):
        mass_matrix(model, q, [-1.0, 0.1, 0.1, 0.1])


# ---------------------------------------------------------------------------
# generated file is current


def test_generated_file_is_current():
    path = ROOT / "tools" / "generate_dynamics.py"
    spec = importlib.util.spec_from_file_location("_aerogs_generate_dynamics", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = (ROOT / "aerogs_cli" / "airframe" / "_generated.py").read_text(encoding="utf-8")
    assert module.render() == text, "run python tools/generate_dynamics.py"


def test_generalized_force_matches_input_matrix():
    from aerogs_cli.airframe import generalized_force, input_matrix

    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.uniform(-1.2, 1.2, 6)
        u = rng.normal(size=6) * np.array([50, 1, 1, 1, 5, 5])
        np.testing.assert_allclose(generalized_force(q, u), input_matrix(q)[0] @ u, rtol=1e-13, atol=1e-12)


def test_generalized_force_batched_equals_single():
    from aerogs_cli.airframe import generalized_force

    rng = np.random.default_rng(12)
    q = rng.uniform(-1.2, 1.2, (20, 6))
    u = rng.normal(size=(20, 6))
    batched = generalized_force(q, u)
    for j in range(20):
        np.testing.assert_allclose(generalized_force(q[j], u[j]), batched[j], rtol=1e-14, atol=1e-14)


def test_inputs_from_force_inverts_the_input_matrix():
    from aerogs_cli.airframe import generalized_force, input_matrix_inverse, inputs_from_force

    rng = np.random.default_rng(13)
    q = rng.uniform(-1.2, 1.2, (30, 6))
    Q = rng.normal(size=(30, 6)) * np.array([50, 1, 1, 1, 5, 5])
    u = inputs_from_force(q, Q)
    np.testing.assert_allclose(u, np.einsum("nij,nj->ni", input_matrix_inverse(q), Q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(generalized_force(q, u), Q, rtol=1e-12, atol=1e-10)
    for j in range(5):  # the one-state path agrees with the batched one
        np.testing.assert_allclose(inputs_from_force(q[j], Q[j]), u[j], rtol=1e-14, atol=1e-14)


def test_allocate_matches_rotor_thrusts_and_saturated():
    from aerogs_cli.airframe import allocate, rotor_thrusts, saturated

    m = ModelConfig()
    rng = np.random.default_rng(14)
    u = rng.normal(size=(40, 6)) * np.array([60, 3, 3, 1, 30, 30]) + np.array([60, 0, 0, 0, 0, 0])
    th, ap, fl = allocate(m, u)
    th2, ap2 = rotor_thrusts(m, u)
    np.testing.assert_array_equal(th, th2)
    np.testing.assert_array_equal(ap, ap2)
    np.testing.assert_array_equal(fl, saturated(m, u))
    assert fl.any() and not fl.all()  # the draw exercises both cases
