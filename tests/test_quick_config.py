"""The README's fast demo, ``aerogs run -c configs/quick.toml``, certifies and validates.

Before: it exited 1 at ``tune`` ("11 of 12 clusters have beta < 1"), and with
``--keep-going`` validation failed (quick's grid and K = 12 over the paper's whole
envelope).  Now quick is a small design over a narrower envelope: 24 of 24 clusters
certified (beta min 1.01), validation passed (dense beta min 1.006), about 20 s of CPU.
"""

from __future__ import annotations

import numpy as np
import pytest

from aerogs_cli.artifacts import read_artifact
from aerogs_cli.core.config import load_config
from aerogs_cli.pipeline import status

from .conftest import QUICK
from .helpers import invoke


@pytest.mark.slow
def test_quick_config_runs_end_to_end_certified_and_validated(tmp_path):
    folder = tmp_path / "quick"
    res = invoke("run", "-c", QUICK, "--artifacts", folder)
    assert res.exit_code == 0, res.output
    assert "done: 7 stages" in res.stdout
    g = read_artifact(folder / "gains.h5", "tune")
    assert len(g["beta"]) == 24 and np.all(g["beta"] >= 1.0), g["beta"]
    v = read_artifact(folder / "validation.h5", "validate")
    assert bool(v.attrs["passed"]), v.attrs["reasons"]
    assert v.attrs["beta_dense_min"] >= 1.0 and v.attrs["mc_diverged"] == 0
    assert "PASSED" in (folder / "validation.md").read_text()
    assert [r.state for r in status(load_config(QUICK), folder)] == ["fresh"] * 7
