"""Stages on the Airframe interface: the paper vehicle as a URDF gives the same samples
and flies the same as the generated paper airframe; an airframe with one arm joint is
sampled on its own grid; an envelope outside the joint limits is refused in one line."""

from __future__ import annotations

import numpy as np
import pytest

from aerogs_cli.airframe import PaperAirframe
from aerogs_cli.core.config import EnvelopeConfig, ModelConfig, SampleConfig, ScenarioConfig, SimulateConfig
from aerogs_cli.laws.base import ComputedTorque
from aerogs_cli.core.errors import InputError
from aerogs_cli.design.sampling import sample
from aerogs_cli.simulation.simulator import simulate

from .test_airframe_urdf import paper_urdf


def test_sampling_the_paper_urdf_equals_sampling_the_generated_model():
    env = EnvelopeConfig(joint_low=-0.5, joint_high=0.5)
    cfg = SampleConfig(joint_grid=3, masses=(0.0, 0.3), dimensions=((0.1, 0.02, 0.02),))
    a, b = sample(ModelConfig(), env, cfg), sample(paper_urdf(), env, cfg)
    for name in ("M", "N", "G", "B", "N_center"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.abs(x - y).max() <= 1e-12 * np.abs(x).max(), name
    np.testing.assert_array_equal(a.schedule, b.schedule)


def test_the_paper_urdf_flies_like_the_paper_airframe():
    """Computed torque on both plants (hand-built chain vs composite-root URDF): same flight to rounding."""
    scen = ScenarioConfig(duration=0.3)
    sim = SimulateConfig(engine="python")
    runs = [simulate(af, ComputedTorque(af, 8.0), scen, sim, k=1, T=0.01) for af in (PaperAirframe(ModelConfig()), paper_urdf())]
    np.testing.assert_allclose(runs[1].q, runs[0].q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(runs[1].rotor_thrust, runs[0].rotor_thrust, rtol=1e-9, atol=1e-9)
    assert np.ptp(runs[0].q[:, 4]) > 1e-3  # the arm moved


def test_sample_of_a_one_joint_airframe_is_a_grid_over_that_joint(tmp_path):
    from aerogs_cli.airframe.urdf import UrdfAirframe
    from aerogs_cli.core.config import AirframeConfig, RotorConfig

    from .test_airframe_cli import urdf

    (tmp_path / "one.urdf").write_text(urdf())
    rot = tuple(RotorConfig(name=f"r{i}", position=(x, y, 0.0), spin=s, k=0.02, thrust_max=10.0)
                for i, (x, y, s) in enumerate([(0.2, 0.2, "ccw"), (-0.2, 0.2, "cw"), (-0.2, -0.2, "ccw"), (0.2, -0.2, "cw")]))  # fmt: skip
    af = UrdfAirframe(AirframeConfig(kind="urdf", urdf=str(tmp_path / "one.urdf"), grasp_frame="tool", rotors=rot))
    assert af.n == 5
    s = sample(af, EnvelopeConfig(joint_low=-0.5, joint_high=0.5), SampleConfig(joint_grid=3, masses=(0.0, 0.1)))
    assert s.schedule.shape == (3 * (1 + 12), 10) and s.M.shape == (39, 5, 5)  # 3 joint points x 13 payloads
    np.testing.assert_array_equal(np.unique(s.q[:, 4]), [-0.5, 0.0, 0.5])
    assert s.layout.names == (af.names[4], "z_dot", "phi_dot", "theta_dot", "psi_dot", af.names[4] + "_dot", "m_p", "a", "b", "c")


def test_envelope_outside_the_joint_limits_is_refused():
    from .test_airframe_urdf import borinot

    with pytest.raises(InputError, match="leaves the airframe's joint limits"):
        sample(borinot(), EnvelopeConfig(joint_low=-2.0, joint_high=0.5), SampleConfig(joint_grid=2, masses=(0.0,)))


def test_dji_m100_tiny_design_runs_sample_to_bound(tmp_path):
    """configs/dji_m100.toml (a URDF no session had seen, written from docs/airframes.md) at
    tiny sizes: sample, elbow, cluster and bound run and write their artifacts."""
    from .conftest import ROOT
    from .helpers import invoke, variant

    base = ROOT / "configs" / "dji_m100.toml"
    cfg = variant(tmp_path / "m100.toml", {
        "airframe.urdf": str(ROOT / "configs" / "airframes" / "dji_m100.urdf"),
        "sample.joint_grid": 3, "sample.masses": [0.0, 0.2],
        "sample.dimensions": [[0.06, 0.04, 0.04], [0.12, 0.08, 0.08]],
        "elbow.k_min": 2, "elbow.k_max": 6, "elbow.k_step": 2, "cluster.k": 2,
        "bound.calibration_batch": 500, "bound.calibration_max": 1000,
    }, base=base)  # fmt: skip
    res = invoke("run", "-c", cfg, "--artifacts", tmp_path / "a", "--until", "bound")
    assert res.exit_code == 0, res.output
    for name in ("samples.h5", "elbow.h5", "clusters.h5", "bounds.h5"):
        assert (tmp_path / "a" / name).is_file(), name
    assert "valid samples" in res.output and "calibrated gamma_m" in res.output


def test_validation_report_has_a_row_per_coordinate_of_the_airframe():
    """validation.md's Monte Carlo table follows the airframe's coordinates: four for a
    vehicle without an arm (the paper's six names made it fail with an IndexError)."""
    from types import SimpleNamespace

    from aerogs_cli.stages.validate import _report

    mc = SimpleNamespace(diverged=np.array([False, False]), rmse=np.full((2, 4), 0.01), max_error=np.full((2, 4), 0.02))
    check = SimpleNamespace(rule="r", measured="1", threshold=">= 1", source="s", passed=True)
    text = _report([("config", "c")], [check], [("result", "PASSED")], mc, None, ("z", "phi", "theta", "psi"))
    rows = [line for line in text.splitlines() if line.startswith(("| z |", "| phi |", "| theta |", "| psi |", "| eps"))]
    assert len(rows) == 4 and rows[0].startswith("| z | m |") and "**PASSED**" in text
