"""The stage commands end to end on the quick config: artifacts, figures, errors.

One session-scoped run of ``aerogs sample / elbow / cluster / bound`` (through typer's
``CliRunner``) feeds every test; tests that damage an artifact work on a copy.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from aerogs_cli.artifacts import read_artifact
from aerogs_cli.artifacts.schema import FILENAMES, REQUIRED_ATTRS, REQUIRED_DATASETS, SCHEMA_VERSION
from aerogs_cli.cli import app
from aerogs_cli.design.clustering import group_mean, sample_features, schedule_normalise
from aerogs_cli.core.config import load_config
from aerogs_cli.core.errors import ConfigError

from .conftest import QUICK

STAGES = ("sample", "elbow", "cluster", "bound")
# a wide terminal, so that rich does not fold the tables that are parsed below
ENV = {"COLUMNS": "400", "TERM": "xterm"}


def _sizes():
    """Samples and clusters of the quick config, counted from the config (343 and 12:
    box sampling, one configuration at rest per grid point)."""
    from aerogs_cli.design.sampling import payload_grid, velocity_vectors

    cfg = load_config(QUICK)
    sc = cfg.sample
    n_vel = len(velocity_vectors(sc, cfg.envelope))
    assert n_vel == (1 if sc.velocity == "box" else sc.n_velocities)
    return sc.joint_grid**2 * len(payload_grid(sc)) * n_vel, int(cfg.cluster.k)


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args], env=ENV)


def _datasets(path: Path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return out


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli-quick")
    results = {}
    for stage in STAGES:
        res = invoke(stage, "-c", QUICK, "--artifacts", folder)
        results[stage] = res
    return folder, results


@pytest.fixture(scope="session")
def arts(quick_run):
    folder, results = quick_run
    for stage, res in results.items():
        assert res.exit_code == 0, (stage, res.output)
    return {st: read_artifact(folder / FILENAMES[st], st) for st in STAGES}


@pytest.fixture
def copy_run(quick_run, tmp_path):
    """A private copy of the quick artifacts folder (for tests that damage it)."""
    folder, _ = quick_run
    dst = tmp_path / "arts"
    shutil.copytree(folder, dst, ignore=shutil.ignore_patterns(".aerogs.lock"))
    return dst


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and p.name != ".aerogs.lock"}


def _assert_one_line_error(res, *needles):
    assert res.exit_code == 2, res.output
    assert isinstance(res.exception, SystemExit)
    err = res.stderr.strip()
    assert "\n" not in err, err
    assert "Traceback" not in res.output
    assert err.startswith("error:")
    for s in needles:
        assert s in err, (s, err)
    return err


# --------------------------------------------------------------------------------------
# the pipeline
# --------------------------------------------------------------------------------------


def test_every_stage_exits_zero_and_prints_a_summary(quick_run):
    folder, results = quick_run
    for stage, res in results.items():
        assert res.exit_code == 0, (stage, res.output)
        assert res.exception is None
        assert f"wrote {folder / FILENAMES[stage]}" in res.stdout
    n, _ = _sizes()
    assert f"{n:,}" in results["sample"].stdout  # valid samples


def test_schema_datasets_and_shapes(arts):
    s, e, c, b = (arts[st] for st in STAGES)
    n, K = _sizes()
    assert s["schedule"].shape == (n, 12)
    for name in ("q", "qd", "N", "G", "N_center"):
        assert s[name].shape == (n, 6), name
    assert s["M"].shape == (n, 6, 6) and s["B"].shape == (n, 6, 6)
    f = c["feature_mean"].shape[0]
    assert f == int(c["feature_keep"].sum()) and 0 < f <= 27
    assert c["labels"].shape == (n,)
    assert c["centroids"].shape == (K, f)
    assert c["feature_scale"].shape == (f,)
    assert c["M_hat"].shape == (K, 6, 6)
    assert c["N_hat"].shape == (K, 6) and c["N_hat_velocity"].shape == (K, 6)
    assert c["schedule_centroids"].shape == (K, 12)
    assert c["counts"].shape == (K,) and c["counts"].sum() == n
    for name in REQUIRED_DATASETS["bound"]:
        assert b[name].shape == (K,), name
    for name in ("gamma_m_train", "gamma_a_train", "calibration/factor_m", "calibration/factor_a",
                 "calibration/count", "calibration/rank_m", "calibration/rank_a"):  # fmt: skip
        assert b[name].shape == (K,), name
    assert b["global/M_hat"].shape == (1, 6, 6) and b["global/N_hat"].shape == (1, 6)
    for name in ("global/nominal_scale", "global/gamma_m", "global/gamma_a"):
        assert b[name].shape == (1,), name
    assert not any(name.startswith("coverage") for name in b.data)  # the old held-out check is gone
    ks = load_config(QUICK).elbow.k_values
    np.testing.assert_array_equal(e["k"], ks)
    assert e["sse"].shape == (len(ks),)
    assert np.all(np.isfinite(e["sse"])) and e["sse"][0] > e["sse"][-1]
    assert e.attrs["chosen_k"] in ks
    for st, art in arts.items():
        assert set(REQUIRED_DATASETS[st]) <= set(art.data), st


def test_root_attributes(quick_run, arts):
    folder, _ = quick_run
    for st, art in arts.items():
        assert set(REQUIRED_ATTRS[st]) <= set(art.attrs), st
        assert art.attrs["stage"] == st
        assert art.attrs["schema_version"] == SCHEMA_VERSION
        assert re.fullmatch(r"[0-9a-f]{64}", art.content_sha256)
        assert json.loads(art.attrs["config_json"]) == load_config(QUICK).model_dump(mode="json")
    # the provenance of every input points at the artifact actually read
    expected_inputs = {"sample": set(), "elbow": {"sample"}, "cluster": {"sample"}, "bound": {"sample", "cluster"}}
    for st, art in arts.items():
        recorded = {d["stage"]: d for d in art.inputs}
        assert set(recorded) == expected_inputs[st], st
        for up, d in recorded.items():
            assert d["content_sha256"] == arts[up].content_sha256
            assert Path(d["path"]).name == FILENAMES[up]
    s, c, b = arts["sample"], arts["cluster"], arts["bound"]
    assert s.attrs["n_invalid"] == 0
    assert list(s.attrs["schedule_names"])[:2] == ["eps1", "eps2"]
    np.testing.assert_array_equal(s.attrs["schedule_low"], s["schedule"].min(axis=0))
    np.testing.assert_array_equal(s.attrs["schedule_high"], s["schedule"].max(axis=0))
    cfg = load_config(QUICK)
    assert c.attrs["k"] == cfg.cluster.k and c.attrs["features"] == cfg.cluster.features
    bc = cfg.bound
    assert (b.attrs["formulation"], b.attrs["bias"], b.attrs["nominal"]) == (bc.formulation, bc.bias, bc.nominal)
    assert b.attrs["percentile"] == bc.percentile
    # the envelope the samples were drawn for, as the sample stage records it
    e = cfg.envelope
    assert s.attrs["velocity"] == b.attrs["velocity"] == cfg.sample.velocity == "box"
    np.testing.assert_array_equal(s.attrs["velocity_box"], e.rates)
    r = np.asarray(e.rates)
    np.testing.assert_array_equal(s.attrs["envelope_low"], np.r_[e.joint_low, e.joint_low, -r, 0, 0, 0, 0])
    np.testing.assert_array_equal(s.attrs["envelope_high"], np.r_[e.joint_high, e.joint_high, r, e.mass_max, e.dims_high])
    np.testing.assert_array_equal(s["qd"], 0.0)
    assert (b.attrs["alpha"], b.attrs["delta"], b.attrs["calibration_seed"]) == (bc.alpha, bc.delta, bc.calibration_seed)


def test_nominal_models_are_member_means(arts):
    s, c = arts["sample"], arts["cluster"]
    labels = c["labels"]
    K = len(c["counts"])
    np.testing.assert_array_equal(c["counts"], [np.sum(labels == k) for k in range(K)])
    z = schedule_normalise(s["schedule"], s.attrs["schedule_low"], s.attrs["schedule_high"])
    for k in range(K):
        m = labels == k
        np.testing.assert_allclose(c["M_hat"][k], s["M"][m].mean(axis=0), rtol=1e-12, atol=1e-15)
        # the bias at the velocity box's centre (box sampling: the samples are at rest)
        np.testing.assert_allclose(c["N_hat"][k], s["N_center"][m].mean(axis=0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c["N_hat_velocity"][k], (s["N_center"] - s["G"])[m].mean(axis=0), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(c["schedule_centroids"][k], z[m].mean(axis=0), rtol=1e-12, atol=1e-15)


def test_stored_standardisation_reproduces_the_clustered_features(arts):
    s, c = arts["sample"], arts["cluster"]
    cfg = load_config(QUICK)
    X, scaler = sample_features(s["M"], s["N_center"], s["G"], kind=cfg.cluster.features, w_n=cfg.cluster.w_n, bias=cfg.bound.bias)
    np.testing.assert_array_equal(c["feature_keep"], scaler.keep)
    np.testing.assert_allclose(c["feature_mean"], scaler.mean, rtol=1e-12)
    np.testing.assert_allclose(c["feature_scale"], scaler.scale, rtol=1e-12)
    np.testing.assert_allclose(group_mean(X, c["labels"], len(c["counts"])), c["centroids"], rtol=1e-9, atol=1e-12)
    sse = ((X - c["centroids"][c["labels"]]) ** 2).sum()
    assert c.attrs["sse"] == pytest.approx(sse, rel=1e-9)


def test_uncertainty_figure_is_drawn_from_the_bounds_artifact(quick_run, arts, tmp_path):
    """The stored figure decodes to the image redrawn from bounds.h5's gamma_m, gamma_a
    alone (and to another one when a cluster's bound changes)."""
    import matplotlib.image as mpimg

    from aerogs_cli.plots.figures import uncertainty_figure
    from aerogs_cli.design.formulations import formulation

    folder, _ = quick_run
    b = arts["bound"]
    form = str(b.attrs["formulation"])
    stored = mpimg.imread(folder / "uncertainty.png")
    assert stored.shape == (672, 960, 4)  # 8 x 5.6 in at 120 dpi
    uncertainty_figure(tmp_path / "again.png", b["gamma_m"], b["gamma_a"], form, formulation(form).a_units, load_config(QUICK).bound.percentile)
    np.testing.assert_array_equal(mpimg.imread(tmp_path / "again.png"), stored)
    gm = b["gamma_m"].copy()
    gm[0] *= 3.0
    uncertainty_figure(tmp_path / "other.png", gm, b["gamma_a"], form, formulation(form).a_units, load_config(QUICK).bound.percentile)
    assert not np.array_equal(mpimg.imread(tmp_path / "other.png"), stored)


def test_rerunning_sample_is_identical(quick_run, arts, copy_run):
    before = _datasets(copy_run / "samples.h5")
    res = invoke("sample", "-c", QUICK, "--artifacts", copy_run)
    assert res.exit_code == 0, res.output
    after = _datasets(copy_run / "samples.h5")
    assert set(after) == set(before)
    for name in before:
        np.testing.assert_array_equal(after[name], before[name], err_msg=name)
        assert after[name].dtype == before[name].dtype
    again = read_artifact(copy_run / "samples.h5", "sample")
    assert again.content_sha256 == arts["sample"].content_sha256


# --------------------------------------------------------------------------------------
# errors: one line, exit 2, nothing else touched
# --------------------------------------------------------------------------------------


def test_cluster_k_above_sample_count_exits_2(copy_run, tmp_path):
    text = QUICK.read_text()
    new, n = re.subn(r"(\[cluster\][^\[]*?)^k\s*=\s*\S+", r"\g<1>k = 100000", text, flags=re.M | re.S)
    assert n == 1
    cfg = tmp_path / "huge-k.toml"
    cfg.write_text(new)
    with pytest.raises(ConfigError, match=f"cluster.k: 100000 is more than the {_sizes()[0]} samples of \\[sample\\]"):
        load_config(cfg)  # refused at load now, before any command starts work
    before = _snapshot(copy_run)
    res = invoke("cluster", "-c", cfg, "--artifacts", copy_run)
    _assert_one_line_error(res, "100000", str(_sizes()[0]))
    assert _snapshot(copy_run) == before


def _truncate(p: Path):
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


def _corrupt(p: Path):
    data = bytearray(p.read_bytes())
    data[:64] = bytes(range(64))  # the HDF5 superblock
    p.write_bytes(bytes(data))


def _empty(p: Path):
    p.write_bytes(b"")


@pytest.mark.parametrize("damage", [_truncate, _corrupt, _empty], ids=["truncated", "corrupt", "empty"])
@pytest.mark.parametrize(
    "target,command,maker",
    [("samples.h5", "cluster", "sample"), ("clusters.h5", "bound", "cluster"), ("samples.h5", "elbow", "sample")],
)
def test_damaged_input_exits_2_naming_file_and_command(copy_run, damage, target, command, maker):
    damage(copy_run / target)
    before = _snapshot(copy_run)
    res = invoke(command, "-c", QUICK, "--artifacts", copy_run)
    err = _assert_one_line_error(res, str(copy_run / target), f"aerogs {maker}")
    assert "truncated or corrupt" in err
    assert _snapshot(copy_run) == before  # the damaged input and every other file untouched


@pytest.mark.parametrize("target,impostor,command,maker", [
    ("samples.h5", "elbow.h5", "cluster", "sample"),
    ("clusters.h5", "bounds.h5", "bound", "cluster"),
])  # fmt: skip
def test_wrong_stage_input_exits_2(copy_run, target, impostor, command, maker):
    shutil.copyfile(copy_run / impostor, copy_run / target)
    before = _snapshot(copy_run)
    res = invoke(command, "-c", QUICK, "--artifacts", copy_run)
    _assert_one_line_error(res, str(copy_run / target), f"aerogs {maker}", "expected stage")
    assert _snapshot(copy_run) == before


def _overwrite_dataset_bytes(path: Path, name: str, payload: bytes):
    """Overwrite the first bytes of an uncompressed dataset's data in place."""
    with h5py.File(path, "r") as f:
        assert f[name].compression is None
        off = f[name].id.get_offset()
    data = bytearray(path.read_bytes())
    data[off : off + len(payload)] = payload
    path.write_bytes(bytes(data))


def test_silently_corrupted_dataset_is_detected(copy_run):
    # M_hat[0, 0, 0]: 5.5 kg -> 55.0 kg, the file otherwise intact
    _overwrite_dataset_bytes(copy_run / "clusters.h5", "M_hat", np.float64(55.0).tobytes())
    res = invoke("bound", "-c", QUICK, "--artifacts", copy_run)
    _assert_one_line_error(res, str(copy_run / "clusters.h5"), "aerogs cluster")


def test_nan_corrupted_dataset_exits_2_without_traceback(copy_run):
    _overwrite_dataset_bytes(copy_run / "clusters.h5", "M_hat", b"\xff" * 64)
    res = invoke("bound", "-c", QUICK, "--artifacts", copy_run)
    _assert_one_line_error(res, str(copy_run / "clusters.h5"))


def test_missing_input_exits_2(copy_run):
    (copy_run / "clusters.h5").unlink()
    before = _snapshot(copy_run)
    res = invoke("bound", "-c", QUICK, "--artifacts", copy_run)
    _assert_one_line_error(res, str(copy_run / "clusters.h5"), "aerogs cluster", "not found")
    assert _snapshot(copy_run) == before


@pytest.mark.parametrize("folder_name", ["run[v2]", "run[/x]"])
def test_error_message_keeps_brackets_in_paths(tmp_path, folder_name):
    # the message is printed verbatim, not as rich markup ('[v2]' kept, '[/x]' no error)
    folder = tmp_path / folder_name
    res = invoke("bound", "-c", QUICK, "--artifacts", folder)
    _assert_one_line_error(res, str(folder / "samples.h5"), "aerogs sample")


# --------------------------------------------------------------------------------------
# inspect
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("stage", STAGES)
def test_inspect_lists_every_dataset(quick_run, stage):
    folder, _ = quick_run
    path = folder / FILENAMES[stage]
    res = invoke("inspect", path)
    assert res.exit_code == 0, res.output
    names = set(_datasets(path))
    # the first column of the datasets table
    rows = [ln for ln in res.stdout.splitlines() if ln.startswith("│")]
    listed = {ln.split("│")[1].strip() for ln in rows}
    missing = names - listed
    assert not missing, missing
    assert f"stage '{stage}'" in res.stdout
    with h5py.File(path, "r") as f:
        shape = f[sorted(names)[0]].shape
    assert str(shape) in res.stdout


def test_inspect_of_a_non_artifact_exits_2(tmp_path):
    p = tmp_path / "junk.h5"
    p.write_bytes(b"not hdf5 at all")
    _assert_one_line_error(invoke("inspect", p), str(p))
