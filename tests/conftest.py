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
