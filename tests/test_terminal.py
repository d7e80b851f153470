"""What the terminal and the files say (issue 11, section 4).

Before: in an 80 x 40 tmux pane ``aerogs run`` overwrote the bottom rows of each
stage's table, the "wrote ..." lines and the next header (validate's PASSED row never
showed; bar text ran into titles: "0:00:08elbow"); to a file it was silent for the whole
run and had no closing line; ``--help`` ate the defaults ("Artifacts folder ."); there
was no ``--version`` nor ``-h``; ``aerogs config`` printed JSON with Infinity/NaN and a
section "validation" where the TOML says ``[validate]``; run from another folder it
printed relative paths.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from aerogs_cli import __version__
from aerogs_cli.core.config import Config, load_config
from aerogs_cli.core.toml_writer import config_to_toml

from .conftest import CERTIFIED, PAPER, QUICK, ROOT
from .helpers import copy_folder, invoke


# --------------------------------------------------------------------------------------
# a real terminal: tmux, 80 x 40
# --------------------------------------------------------------------------------------


def _screen_of(cmd: str, cwd: Path, timeout: float = 300) -> str:
    """Everything a tmux pane of 80 x 40 shows (scrollback included) after ``cmd``."""
    name = f"aerogs-test-{os.getpid()}"
    sock = str(cwd / "tmux.sock")
    tmux = ["tmux", "-S", sock]
    subprocess.run([*tmux, "new-session", "-d", "-s", name, "-x", "80", "-y", "40",
                    f"cd {cwd} && {cmd}; echo __END__; sleep 300"], check=True)  # fmt: skip
    try:
        deadline = time.monotonic() + timeout
        while True:
            out = subprocess.run([*tmux, "capture-pane", "-p", "-J", "-t", name, "-S", "-5000"],
                                 capture_output=True, text=True, check=True).stdout  # fmt: skip
            if "__END__" in out:
                return out
            assert time.monotonic() < deadline, out
            time.sleep(0.5)
    finally:
        subprocess.run([*tmux, "kill-server"], capture_output=True)


@pytest.mark.skipif(shutil.which("tmux") is None, reason="needs tmux")
def test_summaries_are_never_overwritten_in_an_80x40_terminal(pipeline, tmp_path):
    folder = copy_folder(pipeline, tmp_path / "arts")
    for name in ("gains.h5", "validation.h5", "simulation.h5"):
        (folder / name).unlink()  # tune, validate and simulate run, with progress bars
    env = f"COLUMNS= LINES= TERM=xterm-256color {sys.executable} -m aerogs_cli"
    screen = _screen_of(f"{env} run -c {CERTIFIED} --artifacts {folder}", tmp_path)
    lines = screen.splitlines()
    # every stage's header, every table's last row and bottom border, every "wrote" line
    for stage, last_row in (("tune", "Kp range / Kd range"), ("validate", "result"), ("simulate", "controller compute time")):
        assert any(ln.startswith(f"{stage}: ") for ln in lines), (stage, screen)
        assert any(ln.startswith(f"│ {last_row}") for ln in lines), (last_row, screen)
        assert any(ln.startswith(f"wrote {folder}/") and FILES[stage] in ln for ln in lines), (stage, screen)
    assert sum(ln.startswith("└") for ln in lines) == 3, screen
    passed = [ln for ln in lines if ln.startswith("│ result")]
    assert len(passed) == 1 and "PASSED" in passed[0], screen
    # no progress bar left glued to text ("0:00:08elbow"), nor to a warning printed while
    # the bars are shown (e.g. simulate's envelope warning)
    assert not re.search(r"\d:\d\d:\d\d\S", screen), screen
    assert all(ln.startswith("warning: ") for ln in lines if "warning: " in ln), screen
    closing = [ln for ln in lines if ln.startswith("done: ")]
    assert closing == [f"done: 3 stages in {closing[0].split(' in ')[1].split(',')[0]}, results in {folder}, "
                       f"report {folder / 'validation.md'}"], screen  # fmt: skip


FILES = {"tune": "gains.h5", "validate": "validation.h5", "simulate": "simulation.h5"}


# --------------------------------------------------------------------------------------
# not a terminal: progress lines and a closing line
# --------------------------------------------------------------------------------------


def test_progress_lines_when_not_a_terminal(copy, monkeypatch):
    (copy / "gains.h5").unlink()
    monkeypatch.setenv("AEROGS_PROGRESS_INTERVAL", "0")
    res = invoke("run", "-c", CERTIFIED, "--artifacts", copy)
    assert res.exit_code == 0, res.output
    progress = [ln for ln in res.stderr.splitlines() if ln.startswith("  tune: ")]
    assert len(progress) >= 2, res.stderr  # a line per chunk (2 chunks of 6 clusters)
    assert progress[-1].startswith("  tune: 2/2 (100 %)"), progress


def test_quick_stages_print_no_progress_lines_by_default(copy):
    (copy / "gains.h5").unlink()
    res = invoke("tune", "-c", CERTIFIED, "--artifacts", copy)
    assert res.exit_code == 0, res.output
    assert res.stderr == ""  # a stage shorter than the interval (15 s) says nothing extra


def test_run_ends_with_one_closing_line(pipeline):
    res = invoke("run", "-c", CERTIFIED, "--artifacts", pipeline)
    assert res.exit_code == 0, res.output
    last = res.stdout.strip().splitlines()[-1]
    assert re.fullmatch(rf"done: 0 stages in [\d.]+ s, results in {re.escape(str(pipeline))}, "
                        rf"report {re.escape(str(pipeline / 'validation.md'))}", last), last  # fmt: skip


def test_paths_are_absolute_when_run_from_another_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = invoke("sample", "-c", QUICK)
    assert res.exit_code == 0, res.output
    assert f"wrote {tmp_path / 'artifacts' / 'quick' / 'samples.h5'}" in res.stdout


# --------------------------------------------------------------------------------------
# --help, -h, --version
# --------------------------------------------------------------------------------------


def test_help_shows_the_defaults_and_h_is_help():
    res = invoke("tune", "-h")
    assert res.exit_code == 0, res.output
    text = " ".join(res.stdout.split())
    assert "default: artifacts/<config file stem>/" in text, text
    assert "[default: configs/paper.toml]" in text, text
    assert "--allow-stale" in text
    assert invoke("--help").exit_code == 0 and invoke("-h").stdout == invoke("--help").stdout


def test_help_keeps_bracketed_text():
    text = " ".join(invoke("simulate", "-h").stdout.split())
    assert "needs only [scenario] and [simulate]" in text, text
    assert "(default: simulate.controller of the config)" in text, text


def test_version():
    res = invoke("--version")
    assert res.exit_code == 0 and res.stdout.strip() == f"aerogs {__version__}"


# --------------------------------------------------------------------------------------
# aerogs config: TOML that loads back to the same config
# --------------------------------------------------------------------------------------

WAYPOINTS = """
[scenario]
duration = 4.0
z = { type = "waypoints", times = [0.0, 2.0, 4.0], values = [1.0, 1.5, 1.5] }
payload = [{ t = 0.0, mass = 0.5, dims = [0.4, 0.05, 0.05] }]
[validate]
mc_scenarios = 3
[cluster]
k = "elbow"
"""


@pytest.mark.parametrize("source", ["paper.toml", "quick.toml", "paper-literal.toml", "waypoints"])
def test_config_prints_toml_that_loads_back(tmp_path, source):
    path = tmp_path / "w.toml" if source == "waypoints" else ROOT / "configs" / source
    if source == "waypoints":
        path.write_text(WAYPOINTS)
    res = invoke("config", "-c", path)
    assert res.exit_code == 0, res.output
    data = tomllib.loads(res.stdout)
    assert "validate" in data and "validation" not in data
    assert "Infinity" not in res.stdout and "NaN" not in res.stdout
    again = tmp_path / "again.toml"
    again.write_text(res.stdout)
    assert load_config(again) == load_config(path)
    assert config_to_toml(load_config(again)) == res.stdout


def test_paper_toml_spells_out_every_key():
    data = tomllib.loads(PAPER.read_text())
    for name, field in Config.model_fields.items():
        table = field.alias or name
        assert table in data, table
        fields = field.annotation.model_fields
        # every key with a value is spelled out; an unset optional (None) cannot be
        # written in TOML and is documented as a comment instead
        valued = {k for k, f in fields.items() if f.default is not None}
        assert valued <= set(data[table]) <= set(fields), table
