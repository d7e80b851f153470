"""Every stage for n != 6: the schedule vector of n = 4 + m coordinates, the space-filling
joint design, the envelope bound to an airframe's joints, a whole design of a 3-joint arm
(n = 7, tests/arm3.toml) stage by stage, and the figures at n = 9."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aerogs_cli.artifacts import read_artifact
from aerogs_cli.core.config import EnvelopeConfig, JointRange, SampleConfig, TuneConfig, load_config
from aerogs_cli.core.errors import InputError
from aerogs_cli.design.sampling import SCHEDULE_NAMES, SCHEDULE_UNITS, joint_design, joint_points
from aerogs_cli.design.schedule import schedule_vector
from aerogs_cli.design.schedule import ScheduleLayout, bind_envelope, layout_of
from aerogs_cli.design.lookups.dynamics import dynamics_key
from aerogs_cli.design.scheduler import schedule_weights

from .helpers import invoke

ROOT = Path(__file__).resolve().parents[1]
ARM3 = ROOT / "tests" / "arm3.toml"
J = ("flying_arm_5__j_base_link_link_1", "flying_arm_5__j_link_1_link_2", "flying_arm_5__j_link_2_link_3")


# --------------------------------------------------------------------------------------
# the schedule vector for n = 4 + m
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_schedule_layout_has_2n_names_in_the_documented_order(m):
    joints = tuple(f"a{i}" for i in range(m))
    lay = ScheduleLayout(joints, ("rad",) * (m - 1) + ("m",))
    n = 4 + m
    assert (lay.n, lay.width) == (n, 2 * n)
    assert lay.names == joints + ("z_dot", "phi_dot", "theta_dot", "psi_dot") + tuple(j + "_dot" for j in joints) + ("m_p", "a", "b", "c")
    assert lay.units[m - 1] == "m" and lay.units[m] == "m/s" and lay.units[2 * m + 3] == "m/s"  # prismatic last joint
    assert lay.units[-4:] == ("kg", "m", "m", "m")
    assert [len(range(2 * n)[s]) for s in (lay.joint_slots, lay.velocity_slots, lay.payload_slots)] == [m, n, 4]
    rng = np.random.default_rng(m)
    q, qd, p = rng.normal(size=(3, n)), rng.normal(size=(3, n)), rng.uniform(size=(3, 4))
    s = schedule_vector(q, qd, p)
    assert s.shape == (3, 2 * n)
    np.testing.assert_array_equal(s[:, lay.joint_slots], q[:, 4:])
    np.testing.assert_array_equal(s[:, lay.velocity_slots], qd)
    np.testing.assert_array_equal(s[:, lay.payload_slots], p)
    # the dynamics key keeps the joints, zeroes the velocities, puts the payload last
    key = dynamics_key(s)
    np.testing.assert_array_equal(key[:, :m], q[:, 4:])
    assert not key[:, m : m + n].any()
    np.testing.assert_allclose(key[:, -4], np.sqrt(p[:, 0]))


def test_a_vehicle_without_an_arm_has_a_schedule_of_eight():
    lay = ScheduleLayout(())
    assert lay.names == ("z_dot", "phi_dot", "theta_dot", "psi_dot", "m_p", "a", "b", "c")
    env = bind_envelope(EnvelopeConfig(), lay)
    assert joint_points(env, SampleConfig()).shape == (1, 0)
    assert env.ranges()[0].shape == (8,)


def test_the_paper_layout_is_the_paper_schedule():
    assert layout_of(12).names == SCHEDULE_NAMES and layout_of(12).units == SCHEDULE_UNITS
    assert SCHEDULE_NAMES[:2] == ("eps1", "eps2") and len(SCHEDULE_NAMES) == 12
    assert layout_of(18).names[:5] == ("j1", "j2", "j3", "j4", "j5")
    with pytest.raises(InputError):
        layout_of(13)


def test_equal_weights_stand_for_any_width_and_unequal_ones_must_match():
    np.testing.assert_array_equal(schedule_weights((1.0,) * 12, 18), np.ones(18))
    np.testing.assert_array_equal(schedule_weights((2.0,) * 12, 14), np.full(14, 2.0))
    w = np.arange(1.0, 19.0)
    np.testing.assert_array_equal(schedule_weights(w, 18), w)
    with pytest.raises(InputError, match="12 weights for a schedule vector of 18"):
        schedule_weights(np.arange(1.0, 13.0), 18)


# --------------------------------------------------------------------------------------
# the space-filling joint design (m >= 3)
# --------------------------------------------------------------------------------------


def test_joint_design_is_seeded_and_identical_across_runs():
    a, b, c = joint_design(5, 512, 0), joint_design(5, 512, 0), joint_design(5, 512, 1)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (512, 5) and not np.allclose(a, c)
    assert np.all((a >= 0) & (a < 1))


@pytest.mark.parametrize("m,count", [(3, 256), (5, 512)])
def test_joint_design_covers_the_box(m, count):
    x = joint_design(m, count, 7)
    # every axis alone: each of 8 equal bins holds exactly count / 8 points (Sobol balance)
    for j in range(m):
        np.testing.assert_array_equal(np.bincount((x[:, j] * 8).astype(int), minlength=8), np.full(8, count // 8))
    # every pair of axes: each cell of a 4 x 4 grid holds exactly count / 16 points
    for i in range(m):
        for j in range(i + 1, m):
            cells = (x[:, i] * 4).astype(int) * 4 + (x[:, j] * 4).astype(int)
            np.testing.assert_array_equal(np.bincount(cells, minlength=16), np.full(16, count // 16))
    # every cell of the coarse 2^m grid (halves of each axis) is hit
    orthant = ((x >= 0.5) * (2 ** np.arange(m))).sum(axis=1)
    assert np.bincount(orthant, minlength=2**m).min() >= 1
    # and the centred L2 discrepancy is far below that of as many uniform random points
    from scipy.stats import qmc

    rand = np.random.default_rng(7).uniform(size=(count, m))
    assert qmc.discrepancy(x) < 0.5 * qmc.discrepancy(rand)


def test_joint_points_grid_for_two_joints_and_design_scaled_to_each_joints_range():
    grid = joint_points(EnvelopeConfig(joint_low=-0.5, joint_high=0.5), SampleConfig(joint_grid=3))
    np.testing.assert_array_equal(grid[:, 0], np.repeat([-0.5, 0.0, 0.5], 3))  # first joint major
    np.testing.assert_array_equal(grid[:, 1], np.tile([-0.5, 0.0, 0.5], 3))
    env = bind_envelope(EnvelopeConfig(joint_low=-0.4, joint_high=0.4, joints={"b": JointRange(low=0.1, high=0.3)}),
                        ScheduleLayout(("a", "b", "c")))  # fmt: skip
    pts = joint_points(env, SampleConfig(joint_points=64, seed=3))
    assert pts.shape == (64, 3)
    assert pts[:, 1].min() >= 0.1 and pts[:, 1].max() <= 0.3 and np.ptp(pts[:, 1]) > 0.15
    assert pts[:, 0].min() >= -0.4 and pts[:, 0].max() <= 0.4 and np.ptp(pts[:, 0]) > 0.6


# --------------------------------------------------------------------------------------
# the envelope bound to an airframe's joints
# --------------------------------------------------------------------------------------


def test_envelope_gives_each_joint_its_range_and_rate():
    e = EnvelopeConfig(joint_low=-0.5, joint_high=0.5, joint_rate=1.5, z_rate=0.2, body_rate=0.4,
                       joints={"b": JointRange(low=-0.1, rate=0.7)})  # fmt: skip
    env = bind_envelope(e, ScheduleLayout(("a", "b", "c")))
    np.testing.assert_array_equal(env.joint_low, [-0.5, -0.1, -0.5])
    np.testing.assert_array_equal(env.joint_high, [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(env.rates, [0.2, 0.4, 0.4, 0.4, 1.5, 0.7, 1.5])
    low, high = env.ranges()
    assert low.shape == high.shape == (14,)
    np.testing.assert_array_equal(low[:3], [-0.5, -0.1, -0.5])
    np.testing.assert_array_equal(high[3:10], env.rates)
    # the paper's scalar form is the same as before: both joints, both rates
    p = bind_envelope(EnvelopeConfig())
    np.testing.assert_array_equal(p.rates, EnvelopeConfig().rates)
    with pytest.raises(InputError, match="envelope.joints.x: not an arm joint"):
        bind_envelope(EnvelopeConfig(joints={"x": JointRange(low=0.0)}), ScheduleLayout(("a", "b")))


def test_envelope_range_of_a_joint_outside_its_urdf_limits_is_refused():
    from aerogs_cli.airframe import airframe

    cfg = load_config(ARM3)
    af = airframe(cfg)
    bad = cfg.envelope.model_copy(update={"joints": {J[1]: JointRange(low=-1.9)}})
    with pytest.raises(InputError, match=f"envelope range of joint {J[1]} .* leaves its limits"):
        bind_envelope(bad, af)


def test_disturbance_has_n_values_or_none():
    from aerogs_cli.core.config import SimulateConfig
    from aerogs_cli.simulation.simulator import disturbance_vector

    np.testing.assert_array_equal(disturbance_vector(SimulateConfig(), 9), np.zeros(9))  # the default: none, any n
    d = tuple(float(i) for i in range(7))
    np.testing.assert_array_equal(disturbance_vector(SimulateConfig(disturbance=d), 7), d)
    with pytest.raises(InputError, match="simulate.disturbance: 7 values for an airframe with n = 6"):
        disturbance_vector(SimulateConfig(disturbance=d), 6)


def test_tune_gains_per_coordinate():
    t = TuneConfig(gains={"psi": {"kp": (1.0, 50.0)}, "j2": {"kd": (2.0, 9.0)}})
    kp, kd = t.axis_bounds(("z", "phi", "theta", "psi", "j1", "j2", "j3"))
    assert kp[3] == (1.0, 50.0) and kp[0] == t.kp_bounds and len(kp) == 7
    assert kd[5] == (2.0, 9.0) and kd[4] == t.kd_bounds
    with pytest.raises(InputError, match="tune.gains.j2: not a coordinate"):
        t.axis_bounds(("z", "phi", "theta", "psi", "eps1", "eps2"))


# --------------------------------------------------------------------------------------
# a 3-joint arm (n = 7) through every stage
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arm3(tmp_path_factory):
    out = tmp_path_factory.mktemp("arm3")
    res = invoke("run", "-c", ARM3, "--artifacts", out)
    assert res.exit_code == 0, res.output
    assert "Traceback" not in res.output
    return out


def _art(folder, stage, name):
    return read_artifact(folder / name, stage)


def test_arm3_samples_are_a_space_filling_design_over_the_per_joint_envelope(arm3):
    s = _art(arm3, "sample", "samples.h5")
    cfg = load_config(ARM3)
    n = 7
    assert s["q"].shape[1] == n and s["M"].shape[1:] == (n, n) and s["schedule"].shape[1] == 2 * n
    assert len(s["q"]) == cfg.sample.joint_points * 3  # 64 joint points x 3 payloads
    assert list(s.attrs["schedule_names"])[:3] == list(J) and list(s.attrs["schedule_names"])[-4:] == ["m_p", "a", "b", "c"]
    # the third joint has its own range and rate, the others the section's
    np.testing.assert_allclose(s.attrs["envelope_low"][:3], [-0.4, -0.4, -0.3])
    np.testing.assert_allclose(s.attrs["envelope_high"][:3], [0.4, 0.4, 0.2])
    np.testing.assert_allclose(s.attrs["velocity_box"], [0.5, 0.5, 0.5, 0.5, 1.0, 1.0, 0.8])
    q = s["q"][:, 4:]
    assert q[:, 2].min() >= -0.3 and q[:, 2].max() <= 0.2
    assert len(np.unique(q[:, 0])) == cfg.sample.joint_points  # not a grid: every point its own value


def test_arm3_clusters_bounds_and_gains_have_size_n(arm3):
    c = _art(arm3, "cluster", "clusters.h5")
    b = _art(arm3, "bound", "bounds.h5")
    g = _art(arm3, "tune", "gains.h5")
    K, n = 3, 7
    assert c["M_hat"].shape == (K, n, n) and c["N_hat"].shape == (K, n)
    assert c["feature_keep"].shape == (n * (n + 1) // 2 + n,)
    assert c["schedule_centroids"].shape == (K, 2 * n)
    assert b["gamma_m"].shape == (K,) and np.all(np.isfinite(b["gamma_m"])) and int(b.attrs["n_under_calibrated"]) == 0
    assert g["Kp"].shape == g["Kd"].shape == (K, n)
    # [tune.gains] psi = { kp = [5, 500] }: psi's gains inside its own range, the others inside kp_bounds
    assert np.all((g["Kp"][:, 3] >= 5.0 - 1e-9) & (g["Kp"][:, 3] <= 500.0 + 1e-9))
    lo, hi = load_config(ARM3).tune.kp_bounds
    assert np.all((g["Kp"] >= lo - 1e-9) & (g["Kp"] <= hi + 1e-9))
    assert np.all(g["beta"] >= 0.5)


def test_arm3_validation_and_simulation_have_a_row_per_coordinate(arm3):
    v = _art(arm3, "validate", "validation.h5")
    sim = _art(arm3, "simulate", "simulation.h5")
    assert bool(v.attrs["passed"])
    assert v["mc/rmse"].shape == v["mc/max_error"].shape == (2, 7)
    assert v["mc/amplitude"].shape == v["mc/frequency"].shape == (2, 3)  # a sine per arm joint
    # each joint's sine stays inside its own range and rate (the third: [-0.3, 0.2], 0.8 rad/s)
    amp, freq = v["mc/amplitude"], v["mc/frequency"]
    assert np.all(amp[:, 2] <= 0.2 + 1e-12) and np.all(amp[:, :2] <= 0.4 + 1e-12)
    assert np.all(amp[:, 2] * freq[:, 2] <= 0.8 + 1e-12) and np.all(amp[:, :2] * freq[:, :2] <= 1.0 + 1e-12)
    n_steps = int(round(0.3 * 500))
    assert sim["q"].shape == (n_steps, 7) and sim["u"].shape == (n_steps, 7) and sim["rotor_thrust"].shape == (n_steps, 6)
    # the references by joint name: two sines, the third held at 0.1 rad
    np.testing.assert_allclose(sim["q_des"][:, 6], 0.1)
    assert np.ptp(sim["q_des"][:, 4]) > 0.05 and np.ptp(sim["q"][:, 5]) > 0.05
    assert list(sim.attrs["envelope_names"])[:3] == list(J)
    assert sim["envelope/time_outside_reference"].shape == (14,) and not sim["envelope/time_outside_reference"].any()
    for f in ("elbow.png", "uncertainty.png", "beta.png", "validation.png", "tracking.png", "rmse.png", "clusters.png"):
        assert (arm3 / f).stat().st_size > 1000, f


def test_arm3_status_is_fresh_after_the_run(arm3):
    res = invoke("status", "-c", ARM3, "--artifacts", arm3)
    assert res.exit_code == 0, res.output
    assert "stale" not in res.output.lower()


def test_arm3_exports_the_tree_lookup_and_its_c_law_equals_the_python_law(arm3, tmp_path):
    """A space-filling joint design is no product grid: the export flies the k-d tree
    lookup (tests/test_lookup_tree.py), and the C law equals the Python law on the run's
    states (double 1e-12, the same clusters)."""
    from aerogs_cli.airframe import airframe
    from aerogs_cli.design.folder import load_design
    from aerogs_cli.flight import CDesign, CompiledLaw
    from aerogs_cli.flight.tables import law_tables

    res = invoke("export", "-c", ARM3, "--artifacts", arm3, "--out", tmp_path / "export")
    assert res.exit_code == 0, res.output
    assert "AEROGS_LOOKUP_TREE" in (tmp_path / "export" / "aerogs.c").read_text()
    design = load_design(arm3)
    bc = design.controller("scheduled")
    t = law_tables(bc.controller, airframe(design.config), saturation=True, T=bc.T, dt=1 / 500,
                   samples_schedule=np.asarray(design.artifacts["sample"]["schedule"]),
                   labels=np.asarray(design.artifacts["cluster"]["labels"]))  # fmt: skip
    sim = _art(arm3, "simulate", "simulation.h5")
    q, qd = np.asarray(sim["q"]), np.asarray(sim["qd"])
    x = (q, qd, np.asarray(sim["q_des"]), np.asarray(sim["qd_des"]), np.zeros_like(q), np.asarray(sim["payload_declared"]))
    ref = bc.controller.batch(*x)
    got = CompiledLaw(CDesign(t, bounded=True)).batch(*x)
    np.testing.assert_array_equal(got.clusters, ref.clusters)
    assert np.max(np.abs(got.Q - ref.Q)) / np.max(np.abs(ref.Q)) <= 1e-12


# --------------------------------------------------------------------------------------
# figures at n = 9: a panel per coordinate, labels without the joints' shared prefix
# --------------------------------------------------------------------------------------

SHORT9 = ("base_link_link_1",) + tuple(f"link_{i}_link_{i + 1}" for i in range(1, 5))
NAMES9 = ("z", "phi", "theta", "psi") + tuple("flying_arm_5__j_" + j for j in SHORT9)  # configs/borinot-arm5.toml's


def test_tracking_figure_has_a_row_per_coordinate_at_n_9(tmp_path):
    from aerogs_cli.plots.figures import tracking_figure

    t = np.linspace(0, 1, 50)
    q = np.sin(t[:, None] * np.arange(1, 10))
    fig = tracking_figure(tmp_path / "t.png", t, q, q + 0.01, [0.0, 0.5], "scheduled", payloads=[[0.0] * 4, [0.1] * 4],
                          names=NAMES9)  # fmt: skip
    axes = fig.axes
    assert len(axes) == 18
    labels = [a.get_ylabel() for a in axes[::2]]
    assert labels[:4] == ["z [m]", r"$\phi$ [rad]", r"$\theta$ [rad]", r"$\psi$ [rad]"]
    assert labels[4:] == [f"{j} [rad]" for j in SHORT9]  # the shared "flying_arm_5__j_" dropped
    assert all(a.get_ylabel().startswith("error") for a in axes[1::2])
    assert fig.get_size_inches()[1] > 11  # taller than the six-row figure
    # the panels do not overlap
    boxes = [a.get_position() for a in axes[::2]]
    assert all(b0.y0 > b1.y1 for b0, b1 in zip(boxes, boxes[1:]))
    assert (tmp_path / "t.png").stat().st_size > 1000


def test_rmse_and_validation_figures_have_a_group_per_coordinate_at_n_9(tmp_path):
    from aerogs_cli.plots.figures import rmse_figure, validation_figure

    rng = np.random.default_rng(0)
    fig = rmse_figure(tmp_path / "r.png", ["scheduled", "global"], rng.uniform(1e-4, 1e-2, size=(2, 9)), coords=NAMES9)
    az, aq = fig.axes[:2]
    assert [t.get_text() for t in az.get_xticklabels()] == ["z"]
    assert [t.get_text() for t in aq.get_xticklabels()] == ["phi", "theta", "psi", *SHORT9]
    fig = validation_figure(tmp_path / "v.png", rng.uniform(1, 2, 5), rng.uniform(1, 2, 5), rng.uniform(1e-4, 1e-2, (4, 9)),
                            rng.uniform(1e-3, 1e-1, (4, 9)), coords=NAMES9)  # fmt: skip
    aq = fig.axes[2]
    assert len(aq.get_xticklabels()) == 8 and aq.get_xticklabels()[-1].get_text() == "link_4_link_5"


def test_paper_figures_keep_their_six_coordinates(tmp_path):
    from aerogs_cli.plots.figures import rmse_figure, tracking_figure

    t = np.linspace(0, 1, 20)
    fig = tracking_figure(tmp_path / "t.png", t, np.zeros((20, 6)), np.zeros((20, 6)), [0.0], "scheduled")
    assert len(fig.axes) == 12 and tuple(fig.get_size_inches()) == (11.0, 11.0)
    assert fig.axes[8].get_ylabel() == r"$\varepsilon_1$ [rad]"
    fig = rmse_figure(tmp_path / "r.png", ["scheduled"], np.full((1, 6), 1e-3))
    assert [t.get_text() for t in fig.axes[1].get_xticklabels()] == ["phi", "theta", "psi", "eps1", "eps2"]


def _compiled_config(tmp_path, config):
    src = ROOT / config
    text = src.read_text().replace('engine = "python"', 'engine = "compiled"')
    text = text.replace('urdf = "', f'urdf = "{src.parent}/')
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    return cfg


def test_compiled_engine_refuses_an_airframe_without_arm_joints_before_any_work(tmp_path):
    """The C law's coordinates end with at least one arm joint: without one, `aerogs run`
    with the compiled engine stops before sample, in one line, exit 2, and writes nothing."""
    cfg = _compiled_config(tmp_path, "configs/firefly.toml")
    out = tmp_path / "out"
    res = invoke("run", "-c", cfg, "--artifacts", out)
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0] == ('error: simulate.engine = "compiled": the C law needs at least one arm joint;'
                                            ' this airframe has none: set [simulate] engine = "python"'), res.output
    assert not list(out.glob("*.h5")) if out.exists() else True


def test_compiled_engine_flies_three_joints_like_the_python_engine(arm3, tmp_path):
    """A space-filling design of three joints on the compiled engine (the C law's best-first
    lookup over the joint points, ABA over the model tables): the stages that read the
    engine rerun on a copy of the Python engine's design, the scenario's q within 1e-10 rad
    of the Python engine's, validate passes."""
    import shutil

    cfg = _compiled_config(tmp_path, "tests/arm3.toml")
    out = tmp_path / "compiled"
    shutil.copytree(arm3, out)
    res = invoke("run", "-c", cfg, "--artifacts", out)
    assert res.exit_code == 0, res.output
    a, b = _art(arm3, "simulate", "simulation.h5"), _art(out, "simulate", "simulation.h5")
    assert str(b.attrs.get("engine")) == "compiled" and str(a.attrs.get("engine")) == "python"
    assert np.max(np.abs(np.asarray(a["q"]) - np.asarray(b["q"]))) <= 1e-10
    assert bool(_art(out, "validate", "validation.h5").attrs["passed"])
