"""Shared fixtures: the configs and a session-wide artifacts folder.

``QUICK`` is the shipped ``configs/quick.toml``; ``CERTIFIED`` (``tests/certified.toml``)
is quick over a narrower envelope, on which the quick design certifies and validates,
so that the pipeline tests (which need ``aerogs run`` to succeed) run on it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "configs" / "quick.toml"
PAPER = ROOT / "configs" / "paper.toml"
CERTIFIED = ROOT / "tests" / "certified.toml"


@pytest.fixture(scope="session")
def quick_cfg():
    from aerogs_cli.core.config import load_config

    return load_config(QUICK)


@pytest.fixture(scope="session")
def cert_cfg():
    from aerogs_cli.core.config import load_config

    return load_config(CERTIFIED)


@pytest.fixture(scope="session")
def pipeline(tmp_path_factory):
    """The folder of one ``aerogs run -c tests/certified.toml`` per session (do not write into it)."""
    from .helpers import quick_pipeline

    folder, res = quick_pipeline(tmp_path_factory)
    assert res.exit_code == 0, res.output
    return folder


@pytest.fixture
def copy(pipeline, tmp_path):
    """A private copy of the session pipeline folder."""
    from .helpers import copy_folder

    return copy_folder(pipeline, tmp_path / "arts")
