"""URDF airframes: the paper vehicle as a URDF equals the generated model; dynamics
against Pinocchio's articulated-body algorithm on the free-floating model; energy
conservation in unforced flight; the Euler / free-flyer conversion both ways."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from aerogs_cli.airframe import PaperAirframe
from aerogs_cli.airframe.freeflyer import from_pinocchio, to_pinocchio, velocity_map, velocity_map_dot
from aerogs_cli.airframe.paper import paper_rotors
from aerogs_cli.airframe.urdf import UrdfAirframe
from aerogs_cli.core.config import AirframeConfig, ModelConfig, RotorConfig, load_config

from .conftest import ROOT

AIRFRAMES = ROOT / "configs" / "airframes"
BORINOT_ROTORS = [  # hidro-iri/hidro_robots robots/borinot/xacro/definition.urdf.xacro
    (0.0, -0.185, "cw"), (0.0, 0.185, "ccw"), (0.1602146997, 0.0925, "cw"),
    (-0.1602146997, -0.0925, "ccw"), (0.1602146997, -0.0925, "ccw"), (-0.1602146997, 0.0925, "cw"),
]  # fmt: skip


def paper_urdf(model: ModelConfig = ModelConfig()) -> UrdfAirframe:
    t = paper_rotors(model)
    rotors = tuple(
        RotorConfig(name=n, position=tuple(p), spin="ccw" if s > 0 else "cw", k=model.k_psi,
                    thrust_min=model.thrust_min, thrust_max=model.thrust_max)
        for n, p, s in zip(t.names, t.position.tolist(), t.spin)
    )  # fmt: skip
    cfg = AirframeConfig(kind="urdf", urdf=str(AIRFRAMES / "paper.urdf"), grasp_frame="gripper", rotors=rotors)
    return UrdfAirframe(cfg, g=model.g)


def borinot() -> UrdfAirframe:
    rotors = tuple(RotorConfig(name=f"rotor{i}", position=(x, y, 0.05), spin=s, k=0.016894178436859097, thrust_max=19.23)
                   for i, (x, y, s) in enumerate(BORINOT_ROTORS))  # fmt: skip
    cfg = AirframeConfig(kind="urdf", urdf=str(AIRFRAMES / "borinot_flying_arm_2.urdf"),
                         grasp_frame="flying_arm_2__ee", grasp_offset=(0.02, 0.0, 0.0), rotors=rotors)  # fmt: skip
    return UrdfAirframe(cfg)


def borinot_arm5() -> UrdfAirframe:
    """Borinot's base with hextilt's 5-DOF arm (n = 9)."""
    b = borinot().config
    cfg = b.model_copy(update={"urdf": str(AIRFRAMES / "borinot_flying_arm_5.urdf"), "grasp_frame": "flying_arm_5__gripper"})
    return UrdfAirframe(cfg)


def firefly() -> UrdfAirframe:
    """configs/firefly.toml: RotorS's AscTec Firefly, a massless root link with the body
    fixed to it and six rotor links on continuous joints (locked), n = 4."""
    cfg = load_config(ROOT / "configs" / "firefly.toml")
    return UrdfAirframe(cfg.airframe)


def dji_m100() -> UrdfAirframe:
    """configs/dji_m100.toml: the DJI Matrice 100, its gimbal's roll and pitch as the arm (n = 6)."""
    return UrdfAirframe(load_config(ROOT / "configs" / "dji_m100.toml").airframe)


def random_states(rng, n, k=40, nj=None):
    nj = n - 4 if nj is None else nj
    q = np.column_stack([rng.uniform(-1, 1, k), rng.uniform(-0.6, 0.6, (k, 2)), rng.uniform(-np.pi, np.pi, k),
                         rng.uniform(-1.5, 1.5, (k, nj))])  # fmt: skip
    qd = rng.normal(0.0, 1.0, (k, n))
    mass = rng.uniform(0, 1, k) * (rng.uniform(size=k) > 0.2)
    payload = np.column_stack([mass, rng.uniform(0.02, 0.6, (k, 3))])
    return q, qd, payload


def rel(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


def test_paper_as_urdf_equals_generated_model():
    """configs/airframes/paper.urdf through the free-flyer map: M, N, G, B to 1e-12 relative."""
    gen, urdf = PaperAirframe(ModelConfig()), paper_urdf()
    q, qd, p = random_states(np.random.default_rng(1), 6)
    assert rel(urdf.mass_matrix(q, p), gen.mass_matrix(q, p)) < 1e-12
    assert rel(urdf.bias_forces(q, qd, p), gen.bias_forces(q, qd, p)) < 1e-12
    assert rel(urdf.gravity(q, p), gen.gravity(q, p)) < 1e-12
    assert rel(urdf.input_matrix(q), gen.input_matrix(q)) < 1e-15
    # the rotor tables give the same allocation as the exact X inverse
    u = np.random.default_rng(2).normal(0, 3, (20, 6)) + [40, 0, 0, 0, 0, 0]
    assert rel(urdf.thrusts_unsaturated(u), gen.thrusts_unsaturated(u)) < 1e-12
    assert urdf.total_mass() == pytest.approx(gen.total_mass(), rel=1e-15)


@pytest.mark.parametrize("make", [borinot, paper_urdf, borinot_arm5, firefly, dji_m100],
                         ids=["borinot", "paper", "arm5", "firefly", "dji_m100"])
def test_dynamics_against_aba_on_the_free_floating_model(make):
    """M q_ddot + N = Q with q_ddot from Pinocchio's aba (x, y free), mapped to the Euler coordinates."""
    af = make()
    m, d = af.free_flyer()
    rng = np.random.default_rng(3)
    q, qd, p = random_states(rng, af.n, k=15)
    for i in range(len(q)):
        af.set_payload(p[i])
        xy, xy_dot = rng.normal(size=2), rng.normal(size=2)
        qp, vp = to_pinocchio(q[i], qd[i], af.joint_nq, xy, xy_dot)
        tau = rng.normal(0, 5, m.nv)
        a = pin.aba(m, d, qp, vp, tau)
        S = velocity_map(q[i], held=False)  # full coordinates [x, y, z, phi, theta, psi, j]
        qdf = np.r_[xy_dot, qd[i]]
        Sd = velocity_map_dot(q[i], qd[i], xy_dot)
        qdd = np.linalg.solve(S, a - Sd)
        Mp = pin.crba(m, d, qp)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        M = S.T @ Mp @ S
        N = S.T @ pin.rnea(m, d, qp, vp, Sd)
        np.testing.assert_allclose(M @ qdd + N, S.T @ tau, rtol=0, atol=1e-9 * max(1, np.abs(S.T @ tau).max()))
        assert np.allclose(S @ qdf, vp)
        # the held-horizontal model is the same with the x, y rows and columns dropped
        np.testing.assert_allclose(af.mass_matrix(q[i], p[i])[0], M[2:, 2:], rtol=1e-12, atol=1e-14)


def test_plant_and_interface_agree():
    """The composite-root plant (aba) and the free-flyer map give the same M, N, G."""
    af = borinot()
    pl = af.plant()
    q, qd, p = random_states(np.random.default_rng(4), 6, k=10)
    for i in range(len(q)):
        pl.set_payload(p[i])
        np.testing.assert_allclose(pl.mass_matrix(q[i]), af.mass_matrix(q[i], p[i])[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(pl.bias_forces(q[i], qd[i]), af.bias_forces(q[i], qd[i], p[i])[0], rtol=1e-12, atol=1e-13)
        Q = np.random.default_rng(i).normal(size=6)
        qdd = pl.forward_dynamics(q[i], qd[i], Q)
        np.testing.assert_allclose(af.mass_matrix(q[i], p[i])[0] @ qdd + af.bias_forces(q[i], qd[i], p[i])[0], Q, atol=1e-10)


def test_energy_is_conserved_in_unforced_flight():
    """x, y held (a workless constraint), no input: kinetic + potential energy constant under RK4."""
    af = borinot()
    pl = af.plant()
    pl.set_payload([0.2, 0.05, 0.04, 0.03])
    q = np.array([0.0, 0.2, -0.1, 0.3, 0.5, -0.7])
    qd = np.array([0.1, 0.8, -0.5, 0.6, 2.0, -1.5])

    def energy(x, v):
        return 0.5 * v @ pl.mass_matrix(x) @ v + pl.potential_energy(x)

    e0 = energy(q, qd)
    es = []
    for _ in range(50):  # 0.5 s at h = 1 ms
        q, qd = pl.integrate(q, qd, np.zeros(6), np.zeros(6), 1e-3, 10)
        es.append(energy(q, qd))
    drift = np.max(np.abs(np.array(es) - e0))
    kinetic0 = 0.5 * qd @ pl.mass_matrix(q) @ qd
    assert drift < 1e-9 * max(1.0, kinetic0), drift
    assert kinetic0 > 0.1  # the motion is not trivial


def test_euler_free_flyer_conversion_is_exact_both_ways():
    rng = np.random.default_rng(5)
    for nq in [(1, 1), (2, 1), (1, 1, 1, 1, 1)]:
        n = 4 + len(nq)
        for _ in range(20):
            q = np.r_[rng.normal(), rng.uniform(-1.4, 1.4, 2), rng.uniform(-3.1, 3.1), rng.uniform(-3, 3, len(nq))]
            qd = rng.normal(size=n)
            xy, xyd = rng.normal(size=2), rng.normal(size=2)
            qp, vp = to_pinocchio(q, qd, nq, xy, xyd)
            q2, qd2, xy2, xyd2 = from_pinocchio(qp, vp, nq)
            np.testing.assert_allclose(q2, q, atol=1e-12)
            np.testing.assert_allclose(qd2, qd, atol=1e-11)
            np.testing.assert_allclose(np.r_[xy2, xyd2], np.r_[xy, xyd], atol=1e-12)
            # and the other way round from a Pinocchio state
            qr = pin.randomConfiguration(_ff(), -np.ones(7), np.ones(7))
            vr = rng.normal(size=6)
            a, b, c, e = from_pinocchio(qr, vr, ())
            qp3, vp3 = to_pinocchio(a, b, (), c, e)
            np.testing.assert_allclose(_same_quat(qp3, qr), qr, atol=1e-12)
            np.testing.assert_allclose(vp3, vr, atol=1e-12)


def _ff():
    m = pin.Model()
    m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "ff")
    return m


def _same_quat(a, b):
    """``a`` with its quaternion's sign matching ``b``'s (q and -q are one rotation)."""
    a = a.copy()
    if np.dot(a[3:7], b[3:7]) < 0:
        a[3:7] *= -1
    return a


def test_velocity_map_derivative_is_the_time_derivative():
    """S_dot qd from the closed form equals a central difference of S(q(t)) along q(t) = q + t qd."""
    rng = np.random.default_rng(6)
    q, qd = rng.normal(size=6), rng.normal(size=6)
    h = 1e-6
    dS = (velocity_map(q + h * qd, held=False) - velocity_map(q - h * qd, held=False)) / (2 * h)
    np.testing.assert_allclose(velocity_map_dot(q, qd, (0.0, 0.0)), dS[:, 2:] @ qd, atol=1e-8)


def test_velocity_part_of_urdf_bias_is_the_polarised_quadratic_form():
    """The velocity-box bound needs N - G quadratic in q_dot: the coefficients by
    polarisation reproduce N - G at random rates for a URDF airframe."""
    from aerogs_cli.design.velocity_box import quadratic_velocity_bias, velocity_coefficients

    af = borinot()
    rng = np.random.default_rng(7)
    q, qd, p = random_states(rng, 6, k=12)
    c = velocity_coefficients(af, q, p)
    np.testing.assert_allclose(quadratic_velocity_bias(c, qd), af.bias_forces(q, qd, p) - af.gravity(q, p), atol=1e-12)


def test_dynamics_in_one_pass_equals_the_three_calls():
    af = borinot()
    q, qd, p = random_states(np.random.default_rng(8), 6, k=9)
    M, N, G = af.dynamics(q, qd, p)
    np.testing.assert_array_equal(M, af.mass_matrix(q, p))
    np.testing.assert_array_equal(N, af.bias_forces(q, qd, p))
    np.testing.assert_array_equal(G, af.gravity(q, p))
