"""The C rigid-body algorithms over model tables, against Pinocchio and the generated model.

Pinocchio is an independent implementation: its model of a URDF airframe is built with its
own composite root joint (prismatic z, revolute z, y, x), while the tables replace the
free-flyer of a second load of the same file by their own chain; the paper airframe's
tables are built from the [model] constants, not from Pinocchio.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from aerogs_cli.flight.model_tables import ModelTables, paper_tables, tables_from_pinocchio
from aerogs_cli.core.config import ModelConfig
from aerogs_cli.core.errors import CompilerError, InputError
from aerogs_cli.airframe import dynamics as dyn
from aerogs_cli.airframe.pinocchio_plant import PinocchioPlant

DATA = Path(__file__).parent / "data"
URDFS = {
    "borinot": (DATA / "borinot_flying_arm_2.urdf", "flying_arm_2__ee"),
    "hextilt": (DATA / "hextilt_flying_arm_5.urdf", "flying_arm_5__gripper"),
}
EULER = [0, 3, 2, 1]  # pinocchio's held-root order [z, psi, theta, phi] <-> the project's


@pytest.fixture(scope="module")
def cmodel():
    from aerogs_cli.flight.rbd import CModel

    try:
        CModel(paper_tables(ModelConfig()))
    except CompilerError as exc:
        pytest.skip(f"no C runtime: {exc}")
    return CModel


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - b)) / max(np.max(np.abs(b)), 1e-300))


def _payload_inertia(mp, dims, placement) -> pin.Inertia:
    a, b, c = dims
    D = (mp / 12.0) * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    R = placement.rotation
    return pin.Inertia(mp, placement.translation.copy(), R @ D @ R.T)


def _urdf_models(name):
    """(tables, pinocchio model with the held root as a composite joint, payload joint, placement)."""
    path, frame = URDFS[name]
    root = pin.JointModelComposite(pin.JointModelPZ())
    for j in (pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()):
        root.addJoint(j)
    ref = pin.buildModelFromUrdf(str(path), root)
    ff = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    f = ff.frames[ff.getFrameId(frame)]
    offset = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 0.5), np.array([0.01, -0.02, 0.05]))
    placement = f.placement * offset
    tables = tables_from_pinocchio(ff, payload_joint=ff.names[f.parentJoint], payload_placement=placement)
    return tables, ref, f.parentJoint, placement


class _PinRef:
    """Pinocchio on a model whose coordinates are the project's up to a permutation."""

    def __init__(self, model, perm, payload_joint=None, placement=None):
        self.model, self.perm = model, np.asarray(perm)
        self.base = model.inertias[payload_joint].copy() if payload_joint else None
        self.payload_joint, self.placement = payload_joint, placement
        self.data = model.createData()

    def set_payload(self, pay):
        if self.payload_joint is not None:
            self.model.inertias[self.payload_joint] = self.base + _payload_inertia(pay[0], pay[1:], self.placement)

    def p(self, x):  # project order -> pinocchio order
        return np.asarray(x)[self.perm]

    def back(self, y):  # pinocchio order -> project order
        out = np.empty_like(y)
        out[self.perm] = y
        return out

    def all(self, q, qd, qdd, tau):
        m, d = self.model, self.data
        qp, vp = self.p(q), self.p(qd)
        M = pin.crba(m, d, qp)
        M = np.triu(M) + np.triu(M, 1).T
        return dict(
            M=M[np.ix_(np.argsort(self.perm), np.argsort(self.perm))],
            N=self.back(pin.nonLinearEffects(m, d, qp, vp)),
            G=self.back(pin.computeGeneralizedGravity(m, d, qp)),
            tau=self.back(pin.rnea(m, d, qp, vp, self.p(qdd))),
            qdd=self.back(pin.aba(m, d, qp, vp, self.p(tau))),
        )


def _c_all(c, q, qd, qdd, tau, pay):
    return dict(M=c.mass_matrix(q, pay), N=c.bias_forces(q, qd, pay), G=c.gravity(q, pay),
                tau=c.rnea(q, qd, qdd, pay), qdd=c.forward_dynamics(q, qd, tau, pay))  # fmt: skip


def _states(rng, n, k=20):
    for i in range(k):
        q = rng.uniform(-1.5, 1.5, n)
        q[0] = rng.uniform(-2, 2)
        pay = np.zeros(4) if i % 5 == 0 else np.r_[rng.uniform(0.05, 1.0), rng.uniform(0.02, 0.3, 3)]
        yield q, rng.normal(0, 2, n), rng.normal(0, 5, n), rng.normal(0, 10, n), pay


def test_paper_tables_against_pinocchio_and_generated(cmodel):
    mc = ModelConfig()
    c = cmodel(paper_tables(mc))
    plant = PinocchioPlant(mc)
    ref = _PinRef(plant.pin_model, [0, 3, 2, 1, 4, 5])
    worst_pin, worst_gen = 0.0, 0.0
    for q, qd, qdd, tau, pay in _states(np.random.default_rng(21), 6):
        plant.set_payload(pay)
        got, want = _c_all(c, q, qd, qdd, tau, pay), ref.all(q, qd, qdd, tau)
        worst_pin = max(worst_pin, *(_rel(got[k], want[k]) for k in want))
        gen = dict(M=dyn.mass_matrix(mc, q, pay)[0], N=dyn.bias_forces(mc, q, qd, pay)[0], G=dyn.gravity(mc, q, pay)[0])
        worst_gen = max(worst_gen, *(_rel(got[k], gen[k]) for k in gen))
        np.testing.assert_allclose(got["M"], got["M"].T, rtol=0, atol=0)  # both triangles from one value
    assert worst_pin <= 1e-12, worst_pin
    assert worst_gen <= 1e-12, worst_gen


@pytest.mark.parametrize("name", sorted(URDFS))
def test_urdf_airframe_against_pinocchio(cmodel, name):
    tables, ref_model, pj, placement = _urdf_models(name)
    n = tables.n
    assert n == ref_model.nv == 4 + (2 if name == "borinot" else 5)
    c = cmodel(tables)
    ref = _PinRef(ref_model, EULER + list(range(4, n)), pj, placement)
    worst = {}
    for q, qd, qdd, tau, pay in _states(np.random.default_rng(7), n):
        ref.set_payload(pay)
        got, want = _c_all(c, q, qd, qdd, tau, pay), ref.all(q, qd, qdd, tau)
        for k in want:
            worst[k] = max(worst.get(k, 0.0), _rel(got[k], want[k]))
    assert max(worst.values()) <= 1e-12, worst


@pytest.mark.parametrize("name", sorted(URDFS))
def test_gravity_against_pinocchio_on_random_configurations(cmodel, name):
    """aerogs_gravity (joint frames, subtree masses and first moments, rotations about a frame
    axis as two-by-two products, an off-axis joint by Rodrigues) against Pinocchio's
    computeGeneralizedGravity, and against the C RNEA at rest: 200 configurations over whole
    turns, payloads off and on, 1e-12 relative (double)."""
    tables, ref_model, pj, placement = _urdf_models(name)
    n = tables.n
    c = cmodel(tables)
    ref = _PinRef(ref_model, EULER + list(range(4, n)), pj, placement)
    rng = np.random.default_rng(2112)
    z = np.zeros(n)
    worst_pin = worst_rnea = 0.0
    for i in range(200):
        q = rng.uniform(-np.pi, np.pi, n)
        q[0] = rng.uniform(-3.0, 3.0)
        pay = np.zeros(4) if i % 4 == 0 else np.r_[rng.uniform(0.01, 1.5), rng.uniform(0.01, 0.4, 3)]
        ref.set_payload(pay)
        G = c.gravity(q, pay)
        want = ref.back(pin.computeGeneralizedGravity(ref.model, ref.data, ref.p(q)))
        worst_pin = max(worst_pin, _rel(G, want))
        worst_rnea = max(worst_rnea, _rel(G, c.rnea(q, z, z, pay)))
    assert worst_pin <= 1e-12, worst_pin
    assert worst_rnea <= 1e-12, worst_rnea


def test_aba_inverts_rnea_and_crba(cmodel):
    """Second computation inside the C path: M qdd + N = tau with qdd from ABA."""
    tables, *_ = _urdf_models("hextilt")
    c = cmodel(tables)
    for q, qd, _, tau, pay in _states(np.random.default_rng(3), tables.n, 5):
        qdd = c.forward_dynamics(q, qd, tau, pay)
        np.testing.assert_allclose(c.mass_matrix(q, pay) @ qdd + c.bias_forces(q, qd, pay), tau, rtol=0, atol=1e-10)
        np.testing.assert_allclose(c.rnea(q, qd, qdd, pay), tau, rtol=0, atol=1e-10)


def _random_tree(rng):
    """A branching fixed-base tree of every supported joint kind, random placements and inertias."""
    m = pin.Model()
    m.gravity = pin.Motion(np.array([0.3, -0.2, -9.7]), np.zeros(3))
    kinds = [pin.JointModelRX(), pin.JointModelPY(), pin.JointModelRevoluteUnaligned(0.3, -0.5, 0.8),
             pin.JointModelRZ(), pin.JointModelPrismaticUnaligned(-0.2, 0.9, 0.4), pin.JointModelRUBY(),
             pin.JointModelPZ(), pin.JointModelRY()]  # fmt: skip
    parents = [0, 1, 2, 2, 1, 5, 0, 7]  # depth-first, as Pinocchio's crba assumes
    for i, (joint, parent) in enumerate(zip(kinds, parents)):
        placement = pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-3, 3, 3)), rng.uniform(-0.5, 0.5, 3))
        j = m.addJoint(parent, joint, placement, f"j{i}")
        A = rng.normal(size=(3, 3))
        m.appendBodyToJoint(j, pin.Inertia(rng.uniform(0.1, 2), rng.uniform(-0.2, 0.2, 3), A @ A.T + 0.01 * np.eye(3)),
                            pin.SE3.Identity())  # fmt: skip
    return m


def test_random_tree_every_joint_kind(cmodel):
    rng = np.random.default_rng(5)
    m = _random_tree(rng)
    placement = pin.SE3(pin.rpy.rpyToMatrix(0.1, 0.2, 0.3), np.array([0.0, 0.1, -0.2]))
    tables = tables_from_pinocchio(m, payload_joint="j4", payload_placement=placement)
    assert list(tables.parent) == [-1, 0, 1, 1, 0, 4, -1, 6] and list(tables.kind) == [0, 1, 0, 0, 1, 0, 1, 0]
    c = cmodel(tables)
    data = m.createData()
    base = m.inertias[5].copy()
    iq = m.joints[6].idx_q  # the continuous joint: (cos, sin) in pinocchio's q
    for q, qd, qdd, tau, pay in _states(rng, tables.n, 10):
        m.inertias[5] = base + _payload_inertia(pay[0], pay[1:], placement)
        qp = np.r_[q[:iq], np.cos(q[iq]), np.sin(q[iq]), q[iq + 1:]]
        M = pin.crba(m, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        assert _rel(c.mass_matrix(q, pay), M) <= 1e-12
        assert _rel(c.bias_forces(q, qd, pay), pin.nonLinearEffects(m, data, qp, qd)) <= 1e-12
        assert _rel(c.gravity(q, pay), pin.computeGeneralizedGravity(m, data, qp)) <= 1e-12
        z = np.zeros(tables.n)  # the potential-energy gradient against RNEA at rest
        assert _rel(c.gravity(q, pay), c.rnea(q, z, z, pay)) <= 1e-12
        assert _rel(c.rnea(q, qd, qdd, pay), pin.rnea(m, data, qp, qd, qdd)) <= 1e-12
        assert _rel(c.forward_dynamics(q, qd, tau, pay), pin.aba(m, data, qp, qd, tau)) <= 1e-12


def test_float_build_tracks_double(cmodel):
    tables, *_ = _urdf_models("borinot")
    c64, c32 = cmodel(tables), cmodel(tables, "float")
    for q, qd, _, tau, pay in _states(np.random.default_rng(9), tables.n, 5):
        assert c32.mass_matrix(q, pay).dtype == np.float32
        assert _rel(c32.mass_matrix(q, pay), c64.mass_matrix(q, pay)) < 1e-5
        assert _rel(c32.bias_forces(q, qd, pay), c64.bias_forces(q, qd, pay)) < 1e-5
        assert _rel(c32.forward_dynamics(q, qd, tau, pay), c64.forward_dynamics(q, qd, tau, pay)) < 1e-3


def test_flat_layout():
    t = paper_tables(ModelConfig())
    f = t.flat()
    assert f["parent"].dtype == np.int32 and f["rotation"].shape == (54,) and f["inertia"].shape == (36,)
    assert f["inertia"][6 * 3:6 * 3 + 6].tolist() == [0.075, 0.075, 0.12, 0.0, 0.0, 0.0]  # the UAV on phi
    assert t.payload_joint == 5 and t.payload_translation.tolist() == [0.0, 0.0, -0.3]


def _replace(t: ModelTables, **kw) -> ModelTables:
    fields = {k: getattr(t, k) for k in ModelTables.__dataclass_fields__}
    return ModelTables(**{**fields, **kw})


@pytest.mark.parametrize("change, message", [
    (dict(parent=np.array([-1, 0, 1, 2, 5, 4])), "parent must come before"),
    (dict(q_index=np.array([0, 0, 2, 1, 4, 5])), "permutation"),
    (dict(axis=np.tile([0.0, 2.0, 0.0], (6, 1))), "unit"),
    (dict(kind=np.array([0, 0, 0, 0, 0, 3])), "revolute"),
    (dict(mass=np.array([0.0, 0, 0, -1, 0.3, 0.45])), "negative"),
    (dict(payload_joint=6), "payload joint"),
    (dict(com=np.full((6, 3), np.nan)), "not finite"),
    (dict(rotation=np.eye(3)), "shape"),
])  # fmt: skip
def test_bad_tables_refused(change, message):
    with pytest.raises(InputError, match=message):
        _replace(paper_tables(ModelConfig()), **change)


def test_unsupported_joints_refused():
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "hinge")
    m.addJoint(j, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(InputError, match="'ball'.*not a revolute or prismatic"):
        tables_from_pinocchio(m, payload_joint=1)
    with pytest.raises(InputError, match="'gripper' is not a joint"):
        tables_from_pinocchio(m, payload_joint="gripper")
    inner = pin.Model()
    j = inner.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "hinge")
    inner.addJoint(j, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "loose")
    with pytest.raises(InputError, match="floating joint inside the tree"):
        tables_from_pinocchio(inner, payload_joint=1)


_MAIN = r"""
#include <stdio.h>
#include "aerogs_rbd.h"
#include "tables.h"
int main(void)
{
    const aerogs_real q[%(n)d] = {%(q)s}, qd[%(n)d] = {%(qd)s}, tau[%(n)d] = {%(tau)s}, pay[4] = {%(pay)s};
    aerogs_real M[%(n)d * %(n)d], N[%(n)d], qdd[%(n)d];
    int i;
    if (aerogs_crba(&airframe, pay, q, M) || aerogs_bias(&airframe, pay, q, qd, N)
        || aerogs_aba(&airframe, pay, q, qd, tau, qdd)) {
        return 1;
    }
    for (i = 0; i < %(n)d * %(n)d; ++i) printf("%%.17g\n", (double)M[i]);
    for (i = 0; i < %(n)d; ++i) printf("%%.17g\n", (double)N[i]);
    for (i = 0; i < %(n)d; ++i) printf("%%.17g\n", (double)qdd[i]);
    return 0;
}
"""


@pytest.mark.parametrize("precision", ["double", "float"])
def test_rendered_tables_compile_pedantic_and_equal_the_library(cmodel, tmp_path, precision):
    """The const-table export of a URDF airframe, built alone with the strict flags."""
    import subprocess

    from aerogs_cli.core.toolchain import compiler
    from aerogs_cli.flight.build import C_DIR
    from aerogs_cli.flight.model_tables import render_c

    tables, *_ = _urdf_models("borinot")
    (tmp_path / "tables.h").write_text(render_c(tables, "airframe"))
    q, qd, _, tau, pay = next(_states(np.random.default_rng(11), tables.n, 2))
    pay = np.array([0.4, 0.1, 0.2, 0.05])
    fmt = lambda a: ", ".join(repr(float(v)) for v in a)  # noqa: E731
    (tmp_path / "main.c").write_text(_MAIN % dict(n=tables.n, q=fmt(q), qd=fmt(qd), tau=fmt(tau), pay=fmt(pay)))
    flags = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2"] + (["-DAEROGS_FLOAT"] if precision == "float" else [])
    exe = tmp_path / "main"
    subprocess.run([*compiler(), *flags, "-I", str(C_DIR), "-I", str(tmp_path), "-o", str(exe), str(tmp_path / "main.c"),
                    str(C_DIR / "aerogs_rbd.c"), "-lm"], check=True, capture_output=True)  # fmt: skip
    out = np.array(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split(), float)
    c, n = cmodel(tables, precision), tables.n
    want = np.r_[c.mass_matrix(q, pay).ravel(), c.bias_forces(q, qd, pay), c.forward_dynamics(q, qd, tau, pay)]
    if precision == "double":
        np.testing.assert_array_equal(out, want)  # the same code and the same tables, bit for bit
    else:
        assert _rel(out[: n * n], want[: n * n]) < 1e-5
