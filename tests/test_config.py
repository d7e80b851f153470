"""Config validation: defaults, the paper file, and a table of invalid configs."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from aerogs_cli.cli import app
from aerogs_cli.config import Config, load_config, section_hash
from aerogs_cli.errors import ConfigError

from .conftest import PAPER, QUICK

runner = CliRunner()


def test_paper_config_equals_defaults():
    # configs/paper.toml spells out the defaults: loading it gives the default Config.
    cfg = load_config(PAPER)
    assert cfg == Config()


def test_quick_config_differs_only_where_it_says():
    quick = load_config(QUICK)
    assert quick.model == Config().model
    assert quick.sample.joint_grid == 7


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
    ("[sample]\njoint_low = 1.0\njoint_high = -1.0\n", "joint_low must be below joint_high"),
    ("[sample]\nmasses = []\n", "sample.masses"),
    ("[sample]\nmasses = [-0.1, 0.5]\n", "sample.masses"),
    ("[sample]\nmasses = [0.5, 0.5]\n", "masses must be distinct"),
    ("[sample]\ndimensions = []\n", "sample.dimensions"),
    ("[sample]\ndimensions = [[0.1, 0.0, 0.02]]\n", "sample.dimensions"),
    ("[sample]\nn_velocities = 0\n", "sample.n_velocities"),
    ("[sample]\nmax_joint_rate = -1.0\n", "sample.max_joint_rate"),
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
