"""Config validation: defaults, the paper file, and a table of invalid configs."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from aerogs_cli.cli import app
from aerogs_cli.core.config import Config, load_config, section_hash
from aerogs_cli.core.errors import ConfigError

from .conftest import PAPER, QUICK

runner = CliRunner()


def test_paper_config_equals_defaults():
    # configs/paper.toml spells out the defaults: loading it gives the default Config.
    cfg = load_config(PAPER)
    assert cfg == Config()


def test_quick_config_differs_only_where_it_says():
    """quick is the paper's physics and rules over a narrower envelope (the default rates,
    attitude and empty share); its training payloads and scenario lie inside that envelope."""
    quick, d = load_config(QUICK), Config()
    assert quick.model == d.model and quick.scheduler == d.scheduler
    rules = ("min_beta", "beta_rel_tol", "min_envelope_coverage", "min_mu_coverage", "max_diverged",
             "max_joint_error", "max_body_error", "max_saturated_fraction")  # fmt: skip
    assert {r: getattr(quick.validation, r) for r in rules} == {r: getattr(d.validation, r) for r in rules}
    assert quick.bound.model_dump(exclude={"calibration_batch", "calibration_max", "centering_states", "n_jobs"}) == \
        d.bound.model_dump(exclude={"calibration_batch", "calibration_max", "centering_states", "n_jobs"})  # same thresholds
    e, de = quick.envelope, d.envelope
    assert de.joint_low < e.joint_low < e.joint_high < de.joint_high and e.mass_max < de.mass_max
    assert e.rates == de.rates and e.attitude == de.attitude and e.empty_fraction == de.empty_fraction
    assert max(quick.sample.masses) <= e.mass_max
    for dims in quick.sample.dimensions:
        assert all(lo <= x <= hi for lo, x, hi in zip(e.dims_low, dims, e.dims_high))
    assert all(ev.mass <= e.mass_max for ev in quick.scenario.payload)
    assert quick.sample.joint_grid == 11 and quick.cluster.k == 24


def test_certified_test_config_is_quick_over_a_narrower_envelope():
    """tests/certified.toml: quick's rules and budgets over a narrower envelope still, with
    its own (smaller) grid and K."""
    from .conftest import CERTIFIED

    quick, cert = load_config(QUICK), load_config(CERTIFIED)
    for name in ("model", "bound", "tune", "validation", "simulate", "scheduler"):
        assert getattr(cert, name) == getattr(quick, name), name
    e, d = cert.envelope, quick.envelope
    assert d.joint_low < e.joint_low < e.joint_high < d.joint_high and e.mass_max < d.mass_max
    # the training payloads and the scenario's lie inside the envelope
    assert max(cert.sample.masses) <= e.mass_max
    for dims in cert.sample.dimensions:
        assert all(lo <= x <= hi for lo, x, hi in zip(e.dims_low, dims, e.dims_high))
    assert all(ev.mass <= e.mass_max for ev in cert.scenario.payload)


def test_envelope_rates_order():
    e = Config.model_validate({"envelope": {"z_rate": 0.3, "body_rate": 0.2, "joint_rate": 1.1}}).envelope
    assert e.rates == (0.3, 0.2, 0.2, 0.2, 1.1, 1.1)  # [z, phi, theta, psi, eps1, eps2] dots


def test_section_hash_tracks_one_section():
    a = Config()
    b = Config.model_validate({"sample": {"seed": 5}})
    assert section_hash(a, ("model",)) == section_hash(b, ("model",))
    assert section_hash(a, ("sample",)) != section_hash(b, ("sample",))


# (TOML text, a fragment the one-line message must contain)
INVALID = [
    ("[model]\nm_uav = -1.0\n", "model.m_uav"),
    ("[model]\nm_uav = 0\n", "model.m_uav"),
    ("[model]\ninertia_uav = [0.075, 0.075]\n", "model.inertia_uav"),
    ("[model]\ninertia_uav = [0.075, -0.075, 0.12]\n", "model.inertia_uav"),
    ("[model]\nlink1_length = 0.0\n", "model.link1_length"),
    ("[model]\nlink2_mass = -0.45\n", "model.link2_mass"),
    ("[model]\ng = -9.81\n", "model.g"),
    ("[model]\nthrust_min = 40.0\n", "thrust_min must be below thrust_max"),
    ("[model]\nmass = 4.5\n", "model.mass"),  # unknown key
    ("[modle]\nm_uav = 4.5\n", "modle"),  # unknown section
    ("[sample]\njoint_grid = 1\n", "sample.joint_grid"),
    ("[sample]\njoint_grid = 'many'\n", "sample.joint_grid"),
    ("[envelope]\njoint_low = 1.0\njoint_high = -1.0\n", "joint_low must be below joint_high"),
    ("[envelope]\ndims_low = [0.3, 0.02, 0.02]\ndims_high = [0.2, 0.05, 0.05]\n", "dims_high must not be below dims_low"),
    ("[envelope]\njoint_rate = -1.0\n", "envelope.joint_rate"),
    ("[envelope]\nattitude = 0.6\n", "envelope.attitude"),
    ("[envelope]\nempty_fraction = 1.0\n", "envelope.empty_fraction"),
    ("[envelope]\nmass_max = 0.0\n", "envelope.mass_max"),
    # the keys that moved to [envelope] or went away are refused where they were
    ("[sample]\njoint_low = -1.0\n", "sample.joint_low"),
    ("[sample]\nmax_joint_rate = 1.0\n", "sample.max_joint_rate"),
    ("[bound]\ncoverage_samples = 100\n", "bound.coverage_samples"),
    ("[validate]\nmax_coverage_exceed = 0.5\n", "max_coverage_exceed"),
    ("[sample]\nvelocity = \"grid\"\n", "sample.velocity"),
    ("[bound]\nalpha = 0.5\n", "bound.alpha"),
    ("[bound]\ncalibration_batch = 10\n", "bound.calibration_batch"),
    ("[validate]\nmin_envelope_coverage = 1.5\n", "min_envelope_coverage"),
    ("[scheduler]\nlookup = \"nearest\"\n", "scheduler.lookup"),
    ("[sample]\nmasses = []\n", "sample.masses"),
    ("[sample]\nmasses = [-0.1, 0.5]\n", "sample.masses"),
    ("[sample]\nmasses = [0.5, 0.5]\n", "masses must be distinct"),
    ("[sample]\ndimensions = []\n", "sample.dimensions"),
    ("[sample]\ndimensions = [[0.1, 0.0, 0.02]]\n", "sample.dimensions"),
    ("[sample]\nn_velocities = 0\n", "sample.n_velocities"),
    ("[sample]\nseed = -3\n", "sample.seed"),
    ("[sample\njoint_grid = 3\n", "not valid TOML"),
]


@pytest.mark.parametrize("text,fragment", INVALID, ids=[f"bad{i}" for i in range(len(INVALID))])
def test_invalid_config_exits_2_naming_the_field(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=None) as info:
        load_config(path)
    assert fragment in str(info.value)
    result = runner.invoke(app, ["config", "-c", str(path)])
    assert result.exit_code == 2
    assert "Traceback" not in result.output
    lines = [ln for ln in result.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and fragment in lines[0]


def test_missing_config_file_exits_2(tmp_path):
    result = runner.invoke(app, ["config", "-c", str(tmp_path / "nope.toml")])
    assert result.exit_code == 2
    assert "not found" in result.output


def test_fewer_clusters_than_neighbours_says_what_to_set(tmp_path):
    """cluster.k below the default scheduler.k_neighbors (4): the refusal names the value to set."""
    cfg = tmp_path / "k2.toml"
    cfg.write_text(QUICK.read_text().replace("[cluster]\nk = 24", "[cluster]\nk = 2"))
    with pytest.raises(ConfigError, match=r"scheduler.k_neighbors: 4 is more than the 2 clusters .*"
                                          r"set \[scheduler\] k_neighbors = 2 or fewer"):
        load_config(cfg)
    cfg.write_text(QUICK.read_text().replace("[cluster]\nk = 24", "[cluster]\nk = 2\n[scheduler]\nk_neighbors = 2"))
    assert load_config(cfg).scheduler.k_neighbors == 2
