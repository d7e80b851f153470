"""Nothing uncertified flies or ships; a design is never destroyed by a hint or a path
(issue 17, sections 1 and 3).

Before: ``export -c CONFIG`` took the model and the control rate from the config given
now (``link2_mass = 0.9`` shipped beside the old gains, ``control_rate = 100`` changed
the filter gain 0.181 -> 0.632); a design whose gains came from another design, whose
validation failed or was missing, or whose gains were edited (Kp x 10, content hash
recomputed) exported and flew with exit 0; an interrupted export left a mix of old and
new files; ``--out`` as a symlink to the design overwrote its ``simulation.h5``; error
hints omitted ``-c``; two missions named ``m.toml`` from two folders shared ``runs/m``.

Every damaged design here is made from a private copy of the session design by
rewriting one artifact with a valid content hash (what a careful editor would do), so
that only the design-identity check can notice.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

from aerogs_cli.artifacts import Dataset, read_artifact, write_artifact
from aerogs_cli.artifacts.store import PROVENANCE_KEYS

from .conftest import CERTIFIED
from .helpers import copy_folder, invoke, snapshot, variant

EXPORT_FILES = ["aerogs.c", "aerogs.h", "aerogs_tables.json", "example.c"]


# --------------------------------------------------------------------------------------
# helpers: rewrite an artifact with a valid content hash
# --------------------------------------------------------------------------------------


def rewrite(path: Path, stage: str, data=None, attrs=None, provenance=None) -> None:
    """Write ``path`` again with some datasets, stage attributes or provenance replaced
    (``{name: new value}``), keeping the rest; the content hash is recomputed."""
    art = read_artifact(path, stage)
    with h5py.File(path, "r") as f:
        volatile = set()
        f.visititems(lambda n, o: volatile.add(n) if isinstance(o, h5py.Dataset) and o.attrs.get("volatile", False) else None)
    vol_attrs = tuple(json.loads(art.attrs.get("volatile_attrs", "[]")))
    datasets = {n: Dataset((data or {}).get(n, a), art.units.get(n, ""), art.descriptions.get(n, ""), n in volatile)
                for n, a in art.data.items()}  # fmt: skip
    stage_attrs = {k: v for k, v in art.attrs.items() if k not in PROVENANCE_KEYS}
    stage_attrs.update(attrs or {})
    prov = {
        "config_json": art.attrs["config_json"], "config_sha256": art.attrs["config_sha256"],
        "stage_config_sha256": art.attrs["stage_config_sha256"], "inputs": art.inputs,
        "seed": art.attrs["seed"], "elapsed_s": art.attrs["elapsed_s"],
        "sections": json.loads(art.attrs["sections_json"]), "config_reads": json.loads(art.attrs["config_reads_json"]),
        "config_path": art.attrs.get("config_path", ""),
    }  # fmt: skip
    prov.update(provenance or {})
    write_artifact(path, stage, datasets, stage_attrs, prov, volatile_attrs=vol_attrs)


def kp_times_ten(d: Path) -> None:
    g = read_artifact(d / "gains.h5", "tune")
    rewrite(d / "gains.h5", "tune", data={"Kp": g["Kp"] * 10})


def validation_failed(d: Path) -> None:
    rewrite(d / "validation.h5", "validate", attrs={"passed": False, "reasons": ["11 of 12 clusters uncertified"]})


def no_validation(d: Path) -> None:
    (d / "validation.h5").unlink()


def truncated_validation(d: Path) -> None:
    p = d / "validation.h5"
    p.write_bytes(p.read_bytes()[:2000])


def bounds_remade(d: Path) -> None:
    """bounds.h5 changed after tune (gains.h5 now belongs to other bounds): stale."""
    b = read_artifact(d / "bounds.h5", "bound")
    rewrite(d / "bounds.h5", "bound", data={"gamma_m": b["gamma_m"] * 1.5})


def gains_of_another_design(d: Path) -> None:
    """gains.h5 copied from another design: it records other inputs."""
    g = read_artifact(d / "gains.h5", "tune")
    inputs = [dict(r, content_sha256="0" * 64, path=f"/elsewhere/{Path(r['path']).name}") for r in g.inputs]
    rewrite(d / "gains.h5", "tune", provenance={"inputs": inputs})


def validated_with_another_model(d: Path) -> None:
    """validate was run (--allow-stale) with another [model] than the design's."""
    v = read_artifact(d / "validation.h5", "validate")
    sections = dict(json.loads(v.attrs["sections_json"]), model="f" * 64)
    rewrite(d / "validation.h5", "validate", provenance={"sections": sections})


# (damage, exit code, fragment of the one-line refusal, may --allow-uncertified pass it)
REFUSALS = [
    (no_validation, 2, "is not validated", True),
    (truncated_validation, 2, "is not validated", True),
    (validation_failed, 1, "failed its validation (11 of 12 clusters uncertified)", True),
    (kp_times_ten, 2, "validation.h5 checked another gains.h5", True),
    (validated_with_another_model, 2, "validation.h5 and samples.h5 were made with different [model]", True),
    (bounds_remade, 2, "is inconsistent: gains.h5 was made from another bounds.h5", False),
    (gains_of_another_design, 2, "is inconsistent: gains.h5 was made from another clusters.h5", False),
]
IDS = [r[0].__name__ for r in REFUSALS]


def _remake_command(line: str) -> str:
    cmds = re.findall(r"`(aerogs [^`]*)`", line)
    assert cmds, line
    return cmds[0]


def _assert_refusal(res, code: int, fragment: str, design: Path):
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1, res.output
    assert fragment in lines[0], lines[0]
    cmd = _remake_command(lines[0])
    # a complete, safe command: the design's own config and folder
    assert f"aerogs run -c {CERTIFIED} --artifacts {design}" in cmd, cmd


@pytest.mark.parametrize("damage,code,fragment,_", REFUSALS, ids=IDS)
def test_export_refuses_a_design_that_is_not_certified(copy, tmp_path, damage, code, fragment, _):
    damage(copy)
    before = snapshot(copy)
    res = invoke("export", "--design", copy, "--out", tmp_path / "e")
    _assert_refusal(res, code, fragment, copy)
    assert not (tmp_path / "e").exists()
    assert snapshot(copy) == before


@pytest.mark.parametrize("damage,code,fragment,_", REFUSALS, ids=IDS)
def test_simulate_design_refuses_a_design_that_is_not_certified(copy, tmp_path, damage, code, fragment, _):
    damage(copy)
    mission = tmp_path / "m.toml"
    mission.write_text("[scenario]\nduration = 0.5\n")
    res = invoke("simulate", "--design", copy, "-c", mission, "--out", tmp_path / "run")
    _assert_refusal(res, code, fragment, copy)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("damage,code,fragment,allowed", REFUSALS, ids=IDS)
def test_load_design_refuses_with_a_typed_error(copy, damage, code, fragment, allowed):
    from aerogs_cli.design.folder import load_design
    from aerogs_cli.core.errors import DesignRefused

    damage(copy)
    with pytest.raises(DesignRefused) as info:
        load_design(copy)
    assert fragment in str(info.value) and info.value.exit_code == code
    assert info.value.reason in ("stale", "mixed", "unvalidated", "unchecked", "failed")
    if allowed:
        d = load_design(copy, allow_uncertified=True)
        assert d.uncertified and fragment in d.uncertified
    else:
        with pytest.raises(DesignRefused):
            load_design(copy, allow_uncertified=True)


def test_a_certified_design_loads_with_no_refusal(pipeline):
    from aerogs_cli.design.folder import load_design

    assert load_design(pipeline).uncertified == ""


# --------------------------------------------------------------------------------------
# the design alone defines the flight code
# --------------------------------------------------------------------------------------


def _export_doc(folder: Path) -> dict:
    return json.loads((folder / "aerogs_tables.json").read_text())


def test_export_of_a_design_folder_needs_no_config(pipeline, tmp_path, monkeypatch):
    from aerogs_cli.flight.tables import filter_alpha, model_params
    from aerogs_cli.core.config import load_config

    monkeypatch.chdir(tmp_path)  # no configs/ here: nothing but the design folder
    res = invoke("export", "--design", pipeline, "--out", "e")
    assert res.exit_code == 0, res.output
    doc, cfg = _export_doc(tmp_path / "e"), load_config(CERTIFIED)
    np.testing.assert_array_equal(doc["model"]["params"], model_params(cfg.model))
    g = read_artifact(pipeline / "gains.h5", "tune")
    assert doc["actuation"]["alpha"] == filter_alpha(float(g.attrs["T"]), 1 / cfg.simulate.control_rate)
    assert doc["meta"]["certified"] is True
    assert doc["meta"]["inputs"]["validate"] == read_artifact(pipeline / "validation.h5", "validate").content_sha256


def test_export_with_a_config_other_than_the_designs_is_refused_naming_the_values(pipeline, tmp_path):
    other = variant(tmp_path / "other.toml", {"model.link2_mass": 0.9, "model.thrust_max": 12.0,
                                                "simulate.control_rate": 100.0})  # fmt: skip
    res = invoke("export", "-c", other, "--artifacts", pipeline, "--out", tmp_path / "e")
    assert res.exit_code == 2, res.output
    line = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(line) == 1, res.output
    for frag in ("model.link2_mass = 0.9", "model.thrust_max = 12", "simulate.control_rate = 100",
                 f"`aerogs export --design {pipeline}"):  # fmt: skip
        assert frag in line[0], line[0]
    assert not (tmp_path / "e").exists()
    # the design's own config (or one that differs only where the design does not read) exports
    same = variant(tmp_path / "same.toml", {"scenario.duration": 1.0})
    res = invoke("export", "-c", same, "--artifacts", pipeline, "--out", tmp_path / "e")
    assert res.exit_code == 0, res.output
    from aerogs_cli.flight.tables import model_params
    from aerogs_cli.core.config import load_config

    np.testing.assert_array_equal(_export_doc(tmp_path / "e")["model"]["params"], model_params(load_config(CERTIFIED).model))


def test_export_with_the_designs_config_equals_export_of_the_folder(pipeline, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert invoke("export", "-c", CERTIFIED, "--artifacts", pipeline, "--out", a).exit_code == 0
    assert invoke("export", "--design", pipeline, "--out", b).exit_code == 0
    for f in EXPORT_FILES:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


def _gcc(folder: Path, *flags) -> subprocess.CompletedProcess:
    return subprocess.run(["gcc", "-std=c99", "-c", "-o", os.devnull, *flags, str(folder / "aerogs.c")],
                          capture_output=True, text=True)  # fmt: skip


def test_allow_uncertified_writes_code_that_needs_the_acknowledging_macro(copy, tmp_path):
    validation_failed(copy)
    out = tmp_path / "e"
    res = invoke("export", "--design", copy, "--out", out, "--allow-uncertified")
    assert res.exit_code == 0, res.output
    assert "not certified" in res.stderr and "AEROGS_ACK_UNCERTIFIED" in res.stderr
    meta = _export_doc(out)["meta"]
    assert meta["certified"] is False and "failed its validation" in meta["uncertified_reason"]
    bare = _gcc(out)
    assert bare.returncode != 0 and "AEROGS_ACK_UNCERTIFIED" in bare.stderr, bare.stderr
    assert _gcc(out, "-DAEROGS_ACK_UNCERTIFIED").returncode == 0


def test_a_certified_export_compiles_without_the_macro(pipeline, tmp_path):
    assert invoke("export", "--design", pipeline, "--out", tmp_path / "e").exit_code == 0
    assert "AEROGS_ACK_UNCERTIFIED" not in (tmp_path / "e" / "aerogs.h").read_text()
    assert _gcc(tmp_path / "e").returncode == 0


def test_allow_uncertified_never_exports_an_inconsistent_design(copy, tmp_path):
    bounds_remade(copy)
    res = invoke("export", "--design", copy, "--out", tmp_path / "e", "--allow-uncertified")
    assert res.exit_code == 2 and "is inconsistent" in res.output, res.output
    assert not (tmp_path / "e").exists()


def test_simulate_design_allow_uncertified_flies_with_a_warning(copy, tmp_path):
    kp_times_ten(copy)
    mission = tmp_path / "m.toml"
    mission.write_text("[scenario]\nduration = 0.3\n")
    res = invoke("simulate", "--design", copy, "-c", mission, "--out", tmp_path / "run", "--allow-uncertified")
    assert res.exit_code in (0, 1), res.output  # Kp x 10 may well diverge
    assert "warning: design" in res.stderr and "checked another gains.h5" in res.stderr


# --------------------------------------------------------------------------------------
# the export folder is replaced as a whole
# --------------------------------------------------------------------------------------


def test_export_replaces_the_folder_as_a_whole(pipeline, tmp_path):
    out = tmp_path / "e"
    assert invoke("export", "--design", pipeline, "--out", out).exit_code == 0
    (out / "old-build.o").write_text("left by an earlier build")
    assert invoke("export", "--design", pipeline, "--out", out).exit_code == 0
    assert sorted(p.name for p in out.iterdir()) == EXPORT_FILES
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e"]  # no temporary folder left


def test_a_failure_mid_export_leaves_the_previous_export_intact(pipeline, tmp_path, monkeypatch):
    import aerogs_cli.flight.export as ex
    from aerogs_cli.design.folder import load_design

    out = tmp_path / "e"
    assert invoke("export", "--design", pipeline, "--out", out).exit_code == 0
    before = snapshot(out, with_stat=True)

    def broken(*a, **k):
        raise OSError(28, "No space left on device", str(out / "example.c"))

    monkeypatch.setattr(ex, "example_source", broken)
    from aerogs_cli.core.errors import StorageError

    with pytest.raises(StorageError, match="example.c: no space left"):  # typed, naming the file
        ex.export_design(load_design(pipeline), out)
    assert snapshot(out, with_stat=True) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e"]


def test_export_refuses_to_replace_a_folder_that_is_not_an_export(pipeline, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    res = invoke("export", "--design", pipeline, "--out", out)
    assert res.exit_code == 2 and "is not an aerogs export" in res.output, res.output
    assert (out / "notes.txt").read_text() == "mine"


# --------------------------------------------------------------------------------------
# section 3: paths and hints
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("where", ["symlink", "design", "parent", "file"])
def test_export_out_onto_the_design_is_refused(copy, tmp_path, where):
    target = {"design": copy, "parent": copy.parent, "file": copy / "gains.h5", "symlink": tmp_path / "link"}[where]
    if where == "symlink":
        os.symlink(copy, target)
    before = snapshot(copy, with_stat=True)
    res = invoke("export", "--design", copy, "--out", target)
    assert res.exit_code == 2, res.output
    assert "--out" in res.output and "design" in res.output, res.output
    assert snapshot(copy, with_stat=True) == before


@pytest.mark.parametrize("where", ["symlink", "other-design"])
def test_simulate_out_onto_a_design_is_refused(pipeline, copy, tmp_path, where):
    target = tmp_path / "link"
    if where == "symlink":
        os.symlink(copy, target)
    else:
        target = copy
    mission = tmp_path / "m.toml"
    mission.write_text("[scenario]\nduration = 0.3\n")
    before = snapshot(copy, with_stat=True)
    res = invoke("simulate", "--design", pipeline if where == "other-design" else copy, "-c", mission, "--out", target)
    assert res.exit_code == 2, res.output
    assert "--out" in res.output and "design" in res.output, res.output
    assert snapshot(copy, with_stat=True) == before


def test_two_missions_with_one_file_name_never_share_a_run_folder(pipeline, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "m.toml").write_text("[scenario]\nduration = 0.3\n")
    assert invoke("simulate", "--design", pipeline, "-c", "a/m.toml").exit_code == 0
    first = snapshot(tmp_path / "runs" / "m")
    res = invoke("simulate", "--design", pipeline, "-c", "b/m.toml")
    assert res.exit_code == 2, res.output
    assert "runs/m holds the run of" in res.output and "--out" in res.output, res.output
    assert snapshot(tmp_path / "runs" / "m") == first
    # the same mission again replaces its own run
    assert invoke("simulate", "--design", pipeline, "-c", "a/m.toml").exit_code == 0


def _hint_cases(copy: Path, tmp_path: Path):
    """(command, expected exit, the fragments the hint's command must hold)."""
    (copy / "clusters.h5").unlink()
    partial = tmp_path / "partial"
    partial.mkdir()
    shutil.copy(copy / "samples.h5", partial / "samples.h5")
    mission = tmp_path / "m.toml"
    mission.write_text("[scenario]\nduration = 0.3\n")
    return [
        # a stage's missing input, default artifacts folder (cwd = tmp_path)
        (["bound", "-c", CERTIFIED], 2, ["aerogs sample", f"-c {CERTIFIED}", "--artifacts artifacts/certified"]),
        (["bound", "-c", CERTIFIED, "--artifacts", copy], 2, ["aerogs cluster", f"-c {CERTIFIED}", f"--artifacts {copy}"]),
        # a design read for a mission or an export, missing a file
        (["simulate", "--design", copy, "-c", mission], 2, ["aerogs cluster", f"-c {CERTIFIED}", f"--artifacts {copy}"]),
        (["export", "--design", copy], 2, ["aerogs cluster", f"-c {CERTIFIED}", f"--artifacts {copy}"]),
        # samples.h5 alone: it records its config file
        (["export", "--design", partial], 2, ["aerogs cluster", f"-c {CERTIFIED}", f"--artifacts {partial}"]),
        # no design file at all: a placeholder config, never the default one
        (["export", "--design", tmp_path / "none"], 2, ["aerogs run", "-c CONFIG.toml", f"--artifacts {tmp_path / 'none'}"]),
    ]


def test_every_hint_is_a_complete_command(copy, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for args, code, fragments in _hint_cases(copy, tmp_path):
        res = invoke(*args)
        assert res.exit_code == code, (args, res.output)
        cmd = _remake_command(res.output.replace("\n", " "))
        for frag in fragments:
            assert frag in cmd, (args, cmd)


def test_a_stale_input_hint_names_the_config_and_the_folder(copy, tmp_path):
    other = variant(tmp_path / "p98.toml", {"bound.percentile": 98.0})
    res = invoke("tune", "-c", other, "--artifacts", copy)
    assert res.exit_code == 2, res.output
    cmd = _remake_command(res.output.replace("\n", " "))
    assert cmd == f"aerogs run -c {other} --artifacts {copy} --until bound", cmd


@pytest.mark.parametrize("args,fragment", [
    (["export", "--design", "{design}", "-c", CERTIFIED], "give one of them"),
    (["export", "--design", "{design}", "--artifacts", "{design}"], "give one of them"),
    (["export", "--design", "{design}", "--out", "{tmp}/file.txt"], "is a file, not a folder"),
    (["simulate", "-c", CERTIFIED, "--artifacts", "{tmp}/x", "--allow-uncertified"], "--allow-uncertified goes with --design"),
])  # fmt: skip
def test_option_misuse_is_one_line_exit_2(pipeline, tmp_path, args, fragment):
    from .helpers import one_line

    (tmp_path / "file.txt").write_text("mine")
    line = one_line(invoke(*[str(a).format(design=pipeline, tmp=tmp_path) for a in args]))
    assert fragment in line, line
    assert (tmp_path / "file.txt").read_text() == "mine" and not (tmp_path / "x").exists()
