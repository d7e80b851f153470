"""Shared fixtures: the quick config and a session-wide artifacts folder."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "configs" / "quick.toml"
PAPER = ROOT / "configs" / "paper.toml"


@pytest.fixture(scope="session")
def quick_cfg():
    from aerogs_cli.config import load_config

    return load_config(QUICK)


@pytest.fixture(scope="session")
def pipeline(tmp_path_factory):
    """The folder of one ``aerogs run -c quick.toml`` per session (do not write into it)."""
    from .helpers import quick_pipeline

    folder, res = quick_pipeline(tmp_path_factory)
    assert res.exit_code == 0, res.output
    return folder


@pytest.fixture
def copy(pipeline, tmp_path):
    """A private copy of the quick pipeline folder."""
    from .helpers import copy_folder

    return copy_folder(pipeline, tmp_path / "arts")
