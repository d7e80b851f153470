"""Staleness and damage are never silent (issue 11, section 3), and command-line flags
never make results stale nor leave outputs behind (section 1).

Before: after changing ``bound.percentile`` ``aerogs tune`` used the stale ``bounds.h5``
and exited 0; flipped bytes in ``clusters.h5``, a deleted ``gamma_m`` or an edited
``gains.h5`` left ``status`` saying fresh and ``run`` saying "nothing to do"; a Ctrl-C
left ``clusters.png`` at 124 bytes, never redrawn; ``status`` said nothing about a running
``run``; ``simulate --compare`` made the simulation stale and a later plain ``simulate``
left ``comparison.md`` behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from aerogs_cli.core.config import load_config
from aerogs_cli.pipeline import outputs_record, status
from aerogs_cli.pipeline.outputs import _write_output

from .conftest import CERTIFIED
from .helpers import ENV, LOCK, PNG, invoke, slow_tune_config, snapshot, stage_lines, variant


def states(folder: Path, cfg=CERTIFIED, verify=False) -> dict[str, tuple[str, tuple[str, ...]]]:
    return {r.stage: (r.state, r.reasons) for r in status(load_config(cfg), folder, verify=verify)}


def one_error(res) -> str:
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    return lines[0]


# --------------------------------------------------------------------------------------
# a stage refuses stale inputs unless --allow-stale
# --------------------------------------------------------------------------------------


def test_tune_refuses_a_stale_bounds_file(copy, tmp_path):
    # (the example was bound.percentile; calibration_seed makes only bound stale, so
    # that remaking it below is quick)
    cfg = variant(tmp_path / "seed.toml", {"bound.calibration_seed": 4})
    before = snapshot(copy, with_stat=True)
    line = one_error(invoke("tune", "-c", cfg, "--artifacts", copy))
    assert f"input {copy / 'bounds.h5'} is stale" in line
    assert "bound.calibration_seed changed" in line
    assert f"aerogs run -c {cfg} --artifacts {copy} --until bound" in line
    assert "--allow-stale" in line
    assert snapshot(copy, with_stat=True) == before
    # remade as the message says, tune runs
    assert invoke("run", "-c", cfg, "--artifacts", copy, "--until", "bound").exit_code == 0
    assert states(copy, cfg)["tune"][0] == "stale"
    res = invoke("tune", "-c", cfg, "--artifacts", copy)
    assert res.exit_code == 0 and "wrote" in res.stdout, res.output


def test_allow_stale_runs_on_the_stale_input(copy, tmp_path):
    cfg = variant(tmp_path / "p95.toml", {"bound.percentile": 95.0})
    res = invoke("tune", "-c", cfg, "--artifacts", copy, "--allow-stale")
    assert res.exit_code in (0, 1) and "wrote" in res.stdout, res.output
    assert states(copy, cfg)["bound"][0] == "stale"  # still stale: nothing remade it


# --------------------------------------------------------------------------------------
# damaged artifacts: status --verify says so, run remakes them
# --------------------------------------------------------------------------------------


def _flip_bytes(path: Path, dataset: str) -> None:
    with h5py.File(path, "r") as f:
        offset = f[dataset].id.get_offset()
    assert offset is not None, "needs a contiguous dataset"
    with open(path, "r+b") as fh:
        fh.seek(offset + 16)
        b = fh.read(4)
        fh.seek(offset + 16)
        fh.write(bytes(x ^ 0xFF for x in b))


def _delete(path: Path, dataset: str) -> None:
    with h5py.File(path, "r+") as f:
        del f[dataset]


def _edit(path: Path, dataset: str) -> None:
    with h5py.File(path, "r+") as f:
        f[dataset][0, 0] = f[dataset][0, 0] * 1.01


DAMAGE = [
    ("clusters.h5", "M_hat", _flip_bytes, "cluster", "content hash mismatch"),
    ("bounds.h5", "gamma_m", _delete, "bound", "lacks gamma_m"),
    ("gains.h5", "Kp", _edit, "tune", "content hash mismatch"),
]


@pytest.mark.parametrize("name,dataset,damage,stage,why", DAMAGE, ids=[d[0] for d in DAMAGE])
def test_status_verify_names_the_damaged_artifact(copy, name, dataset, damage, stage, why):
    damage(copy / name, dataset)
    plain = states(copy)
    assert plain[stage][0] == "fresh"  # the cheap status reads attributes only ...
    res = invoke("status", "-c", CERTIFIED, "--artifacts", copy, "--verify")
    assert res.exit_code == 0, res.output
    rows = states(copy, verify=True)  # ... --verify reads everything back
    state, reasons = rows[stage]
    assert state == "stale" and reasons[0].startswith("damaged") and why in reasons[0], reasons
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith(f"│ {stage} "))
    assert "stale" in line and "damaged" in line


def test_run_verifies_and_remakes_an_edited_gains_file(copy):
    _edit(copy / "gains.h5", "Kp")
    res = invoke("run", "-c", CERTIFIED, "--artifacts", copy)
    assert res.exit_code == 0, res.output
    assert "tune: damaged" in res.stdout
    assert "nothing to do" not in res.stdout
    assert all(s == "fresh" for s, _ in states(copy, verify=True).values())


# --------------------------------------------------------------------------------------
# figures are outputs: written atomically, a damaged or missing one makes its stage stale
# --------------------------------------------------------------------------------------


def test_a_truncated_figure_makes_its_stage_stale_and_run_redraws_it(copy):
    full = (copy / "clusters.png").read_bytes()
    (copy / "clusters.png").write_bytes(full[:124])  # what a Ctrl-C used to leave
    (copy / "beta.png").unlink()
    rows = states(copy)
    assert rows["simulate"] == ("stale", ("output clusters.png is damaged or was modified",))
    assert rows["tune"] == ("stale", ("output beta.png is missing",))
    res = invoke("run", "-c", CERTIFIED, "--artifacts", copy)
    assert res.exit_code == 0, res.output
    assert (copy / "clusters.png").read_bytes().startswith(PNG) and len((copy / "clusters.png").read_bytes()) > 1000
    assert (copy / "beta.png").exists()
    assert all(s == "fresh" for s, _ in states(copy).values())


def test_an_interrupted_figure_leaves_the_old_one_in_place(tmp_path):
    (tmp_path / "fig.png").write_bytes(b"old figure")

    def draw(p: Path):
        p.write_bytes(b"half a fig")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _write_output(tmp_path, "fig.png", draw)
    assert (tmp_path / "fig.png").read_bytes() == b"old figure"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png"]


def test_outputs_are_recorded_with_their_hashes(pipeline):
    import hashlib
    import json

    rec = json.loads(outputs_record(pipeline, "simulate").read_text())
    assert set(rec["files"]) == {"tracking.png", "clusters.png", "rmse.png"}
    for name, digest in rec["files"].items():
        assert hashlib.sha256((pipeline / name).read_bytes()).hexdigest() == digest


# --------------------------------------------------------------------------------------
# status shows a running run
# --------------------------------------------------------------------------------------


def test_status_shows_the_running_process(copy, tmp_path):
    cfg = slow_tune_config(tmp_path / "slow.toml")
    (copy / "gains.h5").unlink()
    cmd = [sys.executable, "-m", "aerogs_cli", "run", "-c", str(cfg), "--artifacts", str(copy)]
    with open(tmp_path / "run.out", "w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ, **ENV), cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120
        while not ((copy / LOCK).exists() and (copy / LOCK).read_text().split() == [str(proc.pid), "tune"]):
            assert proc.poll() is None, (tmp_path / "run.out").read_text()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        res = invoke("status", "-c", cfg, "--artifacts", copy)
        assert res.exit_code == 0, res.output
        assert f"running (pid {proc.pid}), stage tune" in res.stdout
        line = next(ln for ln in res.stdout.splitlines() if ln.startswith("│ tune "))
        assert f"running (pid {proc.pid})" in line
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    res = invoke("status", "-c", cfg, "--artifacts", copy)
    assert "running (pid" not in res.stdout


# --------------------------------------------------------------------------------------
# --compare and --controller: never stale, nothing left behind
# --------------------------------------------------------------------------------------


def test_cli_flags_do_not_make_results_stale_and_leftovers_are_removed(copy):
    res = invoke("simulate", "-c", CERTIFIED, "--artifacts", copy, "--compare")
    assert res.exit_code == 0, res.output
    assert (copy / "comparison.md").exists() and (copy / "comparison.csv").exists()
    assert all(s == "fresh" for s, _ in states(copy).values()), states(copy)
    with h5py.File(copy / "simulation.h5") as f:
        assert '"comparison":true' in f.attrs["config_json"]  # recorded as run
    res = invoke("simulate", "-c", CERTIFIED, "--artifacts", copy, "--controller", "computed-torque")
    assert res.exit_code == 0, res.output
    assert not (copy / "comparison.md").exists() and not (copy / "comparison.csv").exists()
    assert not (copy / "clusters.png").exists()  # computed torque has no clusters
    assert all(s == "fresh" for s, _ in states(copy).values()), states(copy)
    res = invoke("run", "-c", CERTIFIED, "--artifacts", copy)
    assert "nothing to do" in res.stdout, res.stdout
    with h5py.File(copy / "simulation.h5") as f:
        assert f.attrs["controller"] == "computed-torque"
        assert np.all(f["weights"][()] == 0) or f["neighbors"].shape[1] == 0


# --------------------------------------------------------------------------------------
# a design copied as its *.h5 files alone
# --------------------------------------------------------------------------------------


def test_copied_h5_files_alone_leave_figureless_stages_fresh_and_name_the_missing_figures(pipeline, tmp_path):
    """Before: every stage was stale ("sample: its figures and reports are not recorded",
    though sample draws none) and ``run`` recomputed all seven.  Now a stage without
    figures stays fresh, and one with figures names each missing file."""
    import shutil

    folder = tmp_path / "h5-only"
    folder.mkdir()
    for p in pipeline.glob("*.h5"):
        shutil.copy2(p, folder / p.name)
    st = states(folder)
    assert st["sample"] == ("fresh", ()) and st["cluster"] == ("fresh", ())
    assert st["elbow"] == ("stale", ("its outputs have no record in .outputs/ (elbow.png not in the folder)",))
    assert st["validate"] == ("stale", ("its outputs have no record in .outputs/ (validation.png, validation.md not in the folder)",))
    # a figure copied too, but not its record: present, yet unverifiable
    shutil.copy2(pipeline / "beta.png", folder / "beta.png")
    assert states(folder)["tune"] == ("stale", ("its outputs have no record in .outputs/ (beta.png present but unverifiable)",))
    res = invoke("run", "-c", CERTIFIED, "--artifacts", folder, "--until", "cluster")
    assert res.exit_code == 0, res.output
    assert [s for s, _ in stage_lines(res.stdout)] == ["elbow"]  # sample and cluster are not recomputed
    assert (folder / "elbow.png").read_bytes().startswith(PNG) and states(folder)["elbow"] == ("fresh", ())
