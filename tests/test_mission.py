"""A mission is not a design (issue 11, section 1).

Before: copying ``configs/paper.toml`` to ``mission.toml`` and running ``simulate -c
mission.toml`` asked for the whole design (``artifacts/mission/samples.h5 not found``)
and left an empty folder; pointing ``--artifacts`` at the design overwrote its
``simulation.h5`` and figures and made ``validate`` stale.  A payload of 3 kg, a joint
amplitude of 2.5 rad or a joint rate of 6 rad/s flew with exit 0 and no word; z
waypoints 1.5 m reached 1.588 m silently.
"""

from __future__ import annotations

import json
import re

import h5py
import numpy as np
import pytest

from aerogs_cli.core.config import ScenarioConfig, WaypointsRef, load_config
from aerogs_cli.validation.envelope import NAMES, waypoint_overshoots
from aerogs_cli.simulation.scenario import reference
from aerogs_cli.validation.checks import mc_scenarios

from .conftest import CERTIFIED, PAPER
from .helpers import invoke, snapshot, variant

SHORT = """
[scenario]
duration = 1.0
payload = [{{ t = 0.0, mass = {mass}, dims = [0.1, 0.02, 0.02] }}]
eps1 = {{ type = "sine", amplitude = {amp}, frequency = {freq} }}
eps2 = {{ type = "sine", amplitude = 0.5, frequency = 1.0 }}
"""


def mission(tmp_path, name="m", mass=0.25, amp=0.5, freq=1.0, extra=""):
    path = tmp_path / f"{name}.toml"
    path.write_text(SHORT.format(mass=mass, amp=amp, freq=freq) + extra)
    return path


def test_missions_fly_on_a_finished_design_without_touching_it(pipeline, tmp_path):
    before = snapshot(pipeline, with_stat=True)
    # both inside the design's envelope (tests/certified.toml: payloads up to 0.25 kg)
    for name, mass in (("light", 0.05), ("heavy", 0.25)):
        res = invoke("simulate", "--design", pipeline, "-c", mission(tmp_path, name, mass=mass), "--out", tmp_path / name)
        assert res.exit_code == 0, res.output
        assert "leaves the envelope" not in res.stderr, res.stderr
        assert f"wrote {tmp_path / name / 'simulation.h5'}" in res.stdout
        for f in ("simulation.h5", "tracking.png", "rmse.png", "clusters.png"):
            assert (tmp_path / name / f).exists(), f
        with h5py.File(tmp_path / name / "simulation.h5") as f:
            inputs = {d["stage"]: d["path"] for d in json.loads(f.attrs["inputs_json"])}
            assert inputs == {s: str(pipeline / n) for s, n in
                              (("sample", "samples.h5"), ("cluster", "clusters.h5"), ("bound", "bounds.h5"), ("tune", "gains.h5"))}
            assert np.allclose(f["payload"][:, 0], mass)
            cfg = json.loads(f.attrs["config_json"])
            assert cfg["tune"] == json.loads(load_config(CERTIFIED).tune.model_dump_json())  # the design's
    assert snapshot(pipeline, with_stat=True) == before
    assert all(r.state == "fresh" for r in __import__("aerogs_cli.pipeline").pipeline.status(load_config(CERTIFIED), pipeline))


def test_a_copy_of_paper_toml_is_a_mission_and_its_other_tables_are_ignored(pipeline, tmp_path, monkeypatch):
    text, n = re.subn(r"^duration = 30.0$", "duration = 1.0", PAPER.read_text(), flags=re.M)
    assert n == 1
    (tmp_path / "mission.toml").write_text(text)
    monkeypatch.chdir(tmp_path)
    before = snapshot(pipeline, with_stat=True)
    res = invoke("simulate", "--design", pipeline, "-c", "mission.toml")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "runs" / "mission" / "simulation.h5").exists()  # the default --out
    assert "[sample] of mission.toml is ignored" in res.stderr
    assert not (tmp_path / "artifacts").exists()
    assert snapshot(pipeline, with_stat=True) == before


@pytest.mark.parametrize("args,fragment", [
    (["--out", "{design}"], "is the design folder"),
    (["--artifacts", "{tmp}/x"], "--artifacts and --design exclude each other"),
])  # fmt: skip
def test_a_mission_never_writes_into_its_design(pipeline, tmp_path, args, fragment):
    before = snapshot(pipeline, with_stat=True)
    args = [a.format(design=pipeline, tmp=tmp_path) for a in args]
    res = invoke("simulate", "--design", pipeline, "-c", mission(tmp_path), *args)
    assert res.exit_code == 2 and fragment in res.stderr, res.output
    assert snapshot(pipeline, with_stat=True) == before


def test_an_inconsistent_design_is_refused(copy, tmp_path):
    variant(tmp_path / "seed.toml", {"bound.calibration_seed": 4})
    assert invoke("bound", "-c", tmp_path / "seed.toml", "--artifacts", copy).exit_code == 0  # gains.h5 now from other bounds
    res = invoke("simulate", "--design", copy, "-c", mission(tmp_path), "--out", tmp_path / "out")
    assert res.exit_code == 2, res.output
    assert "is inconsistent: gains.h5 was made from another bounds.h5" in res.stderr
    assert not (tmp_path / "out").exists()  # and no empty folder left


def test_a_missing_design_leaves_no_empty_folder(tmp_path):
    res = invoke("simulate", "--design", tmp_path / "nodesign", "-c", mission(tmp_path), "--out", tmp_path / "out")
    assert res.exit_code == 2 and "not found" in res.stderr
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------
# the envelope check
# --------------------------------------------------------------------------------------

# the session design's declared [envelope] (tests/certified.toml): joints +-0.5 rad,
# joint rates 1.571 rad/s (the default), payloads up to 0.25 kg
OUTSIDE = [
    (dict(mass=3.0), "m_p", "m_p above 0.25 kg (reaches 3)"),
    (dict(amp=2.5), "eps1", "eps1 above 0.5 rad (reaches 2.1"),
    (dict(amp=0.5, freq=12.0), "eps1_dot", "eps1_dot above 1.571 rad/s (reaches 6"),
]


@pytest.mark.parametrize("kw,coord,text", OUTSIDE, ids=[o[1] for o in OUTSIDE])
def test_leaving_the_envelope_warns_and_is_stored(pipeline, tmp_path, kw, coord, text):
    out = tmp_path / "out"
    res = invoke("simulate", "--design", pipeline, "-c", mission(tmp_path, **kw), "--out", out)
    warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("warning: the scenario leaves the envelope")]
    assert len(warnings) == 1 and text in warnings[0], res.stderr
    assert res.exit_code in (0, 1), res.output  # 1: it may well diverge out there
    if res.exit_code == 0:
        with h5py.File(out / "simulation.h5") as f:
            t_out = f["envelope/time_outside_reference"][()]
            assert t_out[NAMES.index(coord)] > 0
            assert f.attrs["envelope_time_outside_reference"] == t_out.max()


@pytest.mark.parametrize("kw,coord,text", OUTSIDE, ids=[o[1] for o in OUTSIDE])
def test_strict_envelope_refuses_before_flying(pipeline, tmp_path, kw, coord, text):
    out = tmp_path / "out"
    res = invoke("simulate", "--design", pipeline, "-c", mission(tmp_path, **kw), "--out", out, "--strict-envelope")
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and text in lines[0] and "--strict-envelope" in lines[0], res.stderr
    assert not out.exists()


def test_inside_the_envelope_nothing_is_said_and_zero_is_stored(pipeline, tmp_path):
    # a mission inside the design's envelope (payload 0.25 kg, joints within +-0.5 rad);
    # the session pipeline's own scenario (quick's joint sines of 1.571 rad) leaves it
    out = tmp_path / "out"
    res = invoke("simulate", "--design", pipeline, "-c", mission(tmp_path, mass=0.25, amp=0.5), "--out", out)
    assert res.exit_code == 0, res.output
    assert "envelope" not in res.stderr, res.stderr
    with h5py.File(out / "simulation.h5") as f:
        assert np.all(f["envelope/time_outside_reference"][()] == 0)
        assert np.all(f["envelope/time_outside"][()] == 0)
        assert f.attrs["envelope_time_outside_reference"] == 0


def test_overshooting_waypoints_warn_and_monotone_stays_between(pipeline, tmp_path):
    z = '\nz = {{ type = "waypoints", times = [0.0, 0.3, 1.0], values = [1.0, 1.5, 1.5]{shape} }}\n'
    res = invoke("simulate", "--design", pipeline, "-c", mission(tmp_path, extra=z.format(shape="")), "--out", tmp_path / "a")
    assert "warning: scenario.z: the cubic reference reaches" in res.stderr, res.output
    sc = ScenarioConfig(duration=1.0, z=WaypointsRef(times=(0.0, 0.3, 1.0), values=(1.0, 1.5, 1.5), shape="monotone"))
    assert waypoint_overshoots(sc) == []
    zz = reference(sc, np.linspace(0, 1, 1001))[0][:, 0]
    assert zz.max() <= 1.5 + 1e-12 and zz.min() >= 1.0 - 1e-12
    cubic = reference(sc.model_copy(update={"z": sc.z.model_copy(update={"shape": "cubic"})}), np.linspace(0, 1, 1001))[0][:, 0]
    assert cubic.max() > 1.5 + 0.01  # what the warning is about


def test_validate_monte_carlo_does_not_read_the_scenario(quick_cfg):
    other = quick_cfg.model_copy(update={"scenario": ScenarioConfig(duration=7.0, initial="rest")})
    assert mc_scenarios(other, 4, 2.0, 0) == mc_scenarios(quick_cfg, 4, 2.0, 0)


def test_a_mission_without_its_design_leaves_no_empty_folder(tmp_path, monkeypatch):
    # before: `simulate -c mission.toml` asked for the whole design and left artifacts/mission/
    monkeypatch.chdir(tmp_path)
    res = invoke("simulate", "-c", mission(tmp_path, "mission"))
    assert res.exit_code == 2 and "samples.h5 not found" in res.stderr, res.output
    assert not (tmp_path / "artifacts" / "mission").exists()
