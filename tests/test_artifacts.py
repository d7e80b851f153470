"""Artifact I/O: atomic writes, provenance, schema checks, one-line failures."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from aerogs_cli.artifacts import Dataset, read_artifact, write_artifact
from aerogs_cli.core.errors import ArtifactError


def _elbow(path, sse=(3.0, 2.0, 1.5)):
    ds = {"k": Dataset(np.array([1, 2, 3]), "1", "K"), "sse": Dataset(np.asarray(sse), "1", "SSE")}
    return write_artifact(path, "elbow", ds, {"chosen_k": 2, "rule": "test"}, {"seed": 7})


def test_roundtrip_keeps_data_units_and_provenance(tmp_path):
    path = tmp_path / "elbow.h5"
    h = _elbow(path)
    art = read_artifact(path, "elbow")
    np.testing.assert_array_equal(art["sse"], [3.0, 2.0, 1.5])
    assert art.units["sse"] == "1" and art.descriptions["k"] == "K"
    assert art.attrs["seed"] == 7 and art.attrs["chosen_k"] == 2
    assert art.content_sha256 == h
    assert {"created_utc", "aerogs_version", "schema_version", "config_sha256"} <= set(art.attrs)


def test_content_hash_ignores_time_but_not_data(tmp_path):
    assert _elbow(tmp_path / "a.h5") == _elbow(tmp_path / "b.h5")
    assert _elbow(tmp_path / "c.h5") != _elbow(tmp_path / "d.h5", sse=(3.0, 2.0, 1.4))


def test_failed_write_leaves_previous_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "elbow.h5"
    _elbow(path)
    before = path.read_bytes()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(h5py.Group, "create_dataset", boom)
    with pytest.raises(RuntimeError):
        _elbow(path, sse=(9.0, 9.0, 9.0))
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["elbow.h5"]


def test_missing_required_entry_is_refused_on_write(tmp_path):
    with pytest.raises(ValueError):
        write_artifact(tmp_path / "e.h5", "elbow", {}, {}, {})


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_damaged_file_gives_one_line_error(tmp_path, damage):
    path = tmp_path / "elbow.h5"
    _elbow(path)
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        path.write_bytes(b"not hdf5 at all" * 50)
    else:
        path.write_bytes(b"")
    with pytest.raises(ArtifactError) as info:
        read_artifact(path, "elbow")
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg and "aerogs elbow" in msg


def test_wrong_stage_and_schema_are_named(tmp_path):
    path = tmp_path / "elbow.h5"
    _elbow(path)
    with pytest.raises(ArtifactError, match="expected stage 'sample'"):
        read_artifact(path, "sample")
    with h5py.File(path, "r+") as f:
        f.attrs["schema_version"] = 0
    with pytest.raises(ArtifactError, match="schema version 0"):
        read_artifact(path, "elbow")


def test_missing_file_names_the_command(tmp_path):
    with pytest.raises(ArtifactError, match="run `aerogs sample -c x.toml`"):
        read_artifact(tmp_path / "samples.h5", "sample", " -c x.toml")
