"""The public design API: a design folder alone rebuilds its controller.

Checks against independent computations: the law's constants from the raw artifacts
(h5py, by hand), the neighbours against the lookup built from a config file, and the
flight controller's step against the simulator's controller on the same inputs.
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from aerogs_cli.design.formulations import sqrtm_spd
from aerogs_cli.design.folder import load_design
from aerogs_cli.core.errors import ArtifactError, InputError
from aerogs_cli.design.sampling import envelope_states

from .helpers import copy_folder, invoke, variant


@pytest.fixture(scope="module")
def design(pipeline):
    return load_design(pipeline)


def test_design_constants_from_the_raw_files(design, pipeline):
    with h5py.File(pipeline / "clusters.h5") as c, h5py.File(pipeline / "bounds.h5") as b, h5py.File(pipeline / "gains.h5") as g:
        M_hat = c["M_hat"][()] * b["nominal_scale"][()][:, None, None]
        assert b.attrs["formulation"] == "normalized" and b.attrs["bias"] == "gravity"
        R = sqrtm_spd(M_hat)
        Kp = R @ (g["Kp"][()][:, :, None] * R)
        np.testing.assert_allclose(design.law.M_hat, M_hat, rtol=1e-14)
        np.testing.assert_allclose(design.law.Kp_q, Kp, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(design.law.N_hat, c["N_hat_velocity"][()])
        # the nominal's parts, as the coverage and the flown-state check read them
        np.testing.assert_array_equal(design.M_hat_mean, c["M_hat"][()])
        np.testing.assert_array_equal(design.nominal_scale, b["nominal_scale"][()])
        np.testing.assert_array_equal(design.N_hat_b, c["N_hat_velocity"][()])  # gravity online
        np.testing.assert_array_equal(design.gamma_m, b["gamma_m"][()])
        assert design.T == g.attrs["T"] and design.e_tol == g.attrs["e_tol"]
    k = design.n_clusters - 1
    cl = design.cluster(k)
    np.testing.assert_array_equal(cl.Kp, design.Kp[k])
    assert cl.beta == design.beta[k] and cl.members > 0
    with pytest.raises(InputError):
        design.cluster(design.n_clusters)


def test_neighbours_match_the_pipelines_own_controller(design, pipeline, cert_cfg):
    from aerogs_cli.artifacts import read_artifact
    from aerogs_cli.design.folder import design_of

    arts = [read_artifact(pipeline / f, s) for f, s in (("samples.h5", "sample"), ("clusters.h5", "cluster"), ("bounds.h5", "bound"), ("gains.h5", "tune"))]
    ref = design_of(*arts).controller("scheduled", cert_cfg).controller
    st = envelope_states(design.envelope, 300, seed=5)
    a, b = design.neighbours(st.schedule), ref.lookup.query(st.schedule)
    np.testing.assert_array_equal(a.clusters, b.clusters)
    np.testing.assert_allclose(a.weights, b.weights, rtol=0, atol=0)
    np.testing.assert_allclose(a.weights.sum(axis=1), 1.0, rtol=1e-14)
    with pytest.raises(InputError):
        design.neighbours(np.full(12, np.nan))


def test_flight_controller_steps_like_the_law_and_actuation_by_hand(design):
    fc = design.flight_controller()
    law = design.controller("scheduled").controller
    rng = np.random.default_rng(2)
    q = np.r_[1.0, 0.01, -0.02, 0.0, 0.3, -0.4]
    qd = rng.normal(scale=0.1, size=6)
    q_des, qd_des, qdd_des = q + 0.01, np.zeros(6), np.zeros(6)
    payload = np.array([0.1, 0.1, 0.02, 0.02])
    step = fc.step(q, qd, q_des, qd_des, qdd_des, payload)  # first step: the filter starts at qd
    cmd = law(q, qd, q_des, qd_des, qdd_des, payload)
    np.testing.assert_allclose(step.Q, cmd.Q, rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(step.clusters, cmd.clusters)
    assert step.rotor_thrusts.shape == (4,) and np.all(step.rotor_thrusts >= 0)


def test_a_design_folder_is_self_describing(pipeline, tmp_path):
    # only the design artifacts and their validation, no config file anywhere
    d = tmp_path / "design"
    d.mkdir()
    for f in ("samples.h5", "clusters.h5", "bounds.h5", "gains.h5", "validation.h5"):
        shutil.copy(pipeline / f, d / f)
    a, b = load_design(d), load_design(pipeline)
    np.testing.assert_array_equal(a.law.Kp_q, b.law.Kp_q)
    assert a.config == b.config


def test_mixed_or_missing_artifacts_are_refused(pipeline, tmp_path):
    with pytest.raises(ArtifactError, match="not found"):
        load_design(tmp_path / "nowhere")
    d = tmp_path / "partial"
    d.mkdir()
    shutil.copy(pipeline / "samples.h5", d / "samples.h5")
    with pytest.raises(ArtifactError, match="clusters.h5"):
        load_design(d)
    # bounds remade with another percentile, gains not: refused, not silently combined
    d = copy_folder(pipeline, tmp_path / "remade")
    cfg = variant(tmp_path / "p98.toml", {"bound.percentile": 98.0})
    res = invoke("bound", "-c", cfg, "--artifacts", d)
    assert res.exit_code == 0, res.output
    with pytest.raises(ArtifactError, match="inconsistent: gains.h5 was made from another bounds.h5"):
        load_design(d)


def test_simulate_flies_the_designs_recorded_bias_formulation_and_T(copy, tmp_path):
    """``tune.T`` and ``bound.bias`` changed after the design was made: simulate (run
    stale on purpose) still flies the law recorded in the folder, not the config's."""
    from aerogs_cli.artifacts import read_artifact
    from aerogs_cli.core.config import load_config
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.pipeline import run_stage

    before = read_artifact(copy / "simulation.h5", "simulate")
    q0, u0 = before["q"], before["u"]
    design = load_design(copy)
    assert design.gravity_online and design.T == 0.01
    cfg = load_config(variant(tmp_path / "changed.toml", {"tune.T": 0.05, "bound.bias": "constant"}))
    arts = [read_artifact(copy / f, s) for f, s in (("samples.h5", "sample"), ("clusters.h5", "cluster"),
                                                     ("bounds.h5", "bound"), ("gains.h5", "tune"))]  # fmt: skip
    for name in ("scheduled", "hard-switch", "computed-torque"):
        bc = design_of(*arts).controller(name, cfg)
        assert bc.T == design.T != cfg.tune.T
        if name != "computed-torque":
            assert bc.controller.design.gravity_online  # bounds.h5's bias, not the config's "constant"
            np.testing.assert_array_equal(bc.controller.design.N_hat, design.law.N_hat)
    run_stage("simulate", cfg, copy, allow_stale=True, lock=False)
    after = read_artifact(copy / "simulation.h5", "simulate")
    np.testing.assert_array_equal(after["q"], q0)
    np.testing.assert_array_equal(after["u"], u0)
