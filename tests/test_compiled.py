"""The compiled law and plant: generated C is current, C equals the Python/Pinocchio code.

Numerical targets (quick design): the C law's Q and rotor thrusts equal the Python law's
to 1e-12 relative to the largest entry (double) and 1e-4 (float), with the same
clusters; the C RK4 plant equals Pinocchio's to 1e-12.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from aerogs_cli.core.config import load_config
from aerogs_cli.core.errors import CompilerError

from .conftest import QUICK, ROOT


def _generator():
    spec = importlib.util.spec_from_file_location("_aerogs_generate_dynamics_c", ROOT / "tools" / "generate_dynamics.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generated_c_is_current():
    text = (ROOT / "aerogs_cli" / "flight" / "c" / "dynamics.inc").read_text(encoding="utf-8")
    assert _generator().render_c() == text, "run python tools/generate_dynamics.py"


@pytest.fixture(scope="module")
def cfg():
    return load_config(QUICK)


@pytest.fixture(scope="module")
def runtime():
    from aerogs_cli.flight import load_runtime

    return load_runtime("double")


def _states(rng, n):
    q = rng.uniform(-1.2, 1.2, (n, 6))
    qd = rng.normal(size=(n, 6))
    pay = np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 0.6, (n, 3))])
    return q, qd, pay


def test_c_dynamics_match_generated_numpy(cfg, runtime):
    """M, N and G from the generated C equal the generated numpy code (via computed torque)."""
    from aerogs_cli.flight.tables import model_params
    from aerogs_cli.airframe import bias_forces, gravity, mass_matrix

    ffi, lib = runtime.ffi, runtime.lib
    rng = np.random.default_rng(3)
    q, qd, pay = _states(rng, 20)
    params = model_params(cfg.model)
    zero = np.zeros(6)
    worst = 0.0
    for i in range(len(q)):
        M, N, G = (f(cfg.model, q[i], *a, pay[i])[0] for f, a in ((mass_matrix, ()), (bias_forces, (qd[i],)), (gravity, ())))

        def ct(qdd, v):
            out = np.zeros(6)
            lib.ag_computed_torque(ffi.from_buffer("double[]", params), 0.0, 0.0, ffi.from_buffer("double[]", q[i]),
                                   ffi.from_buffer("double[]", v), ffi.from_buffer("double[]", q[i]),
                                   ffi.from_buffer("double[]", v), ffi.from_buffer("double[]", qdd),
                                   ffi.from_buffer("double[]", pay[i]), ffi.from_buffer("double[]", out))  # fmt: skip
            return out

        N_c = ct(zero, qd[i])
        M_c = np.column_stack([ct(np.eye(6)[j], qd[i]) - N_c for j in range(6)])
        G_c = ct(zero, zero)
        worst = max(worst, np.abs(M_c - M).max() / np.abs(M).max(), np.abs(N_c - N).max() / np.abs(N).max(),
                    np.abs(G_c - G).max() / np.abs(G).max())  # fmt: skip
    assert worst < 1e-13


def test_c_plant_matches_pinocchio(cfg, runtime):
    """RK4 on the generated M, N equals RK4 on Pinocchio's ABA (the independent plant)."""
    from aerogs_cli.flight.tables import model_params
    from aerogs_cli.airframe import PinocchioPlant

    ffi, lib = runtime.ffi, runtime.lib
    rng = np.random.default_rng(4)
    q, qd, pay = _states(rng, 5)
    plant = PinocchioPlant(cfg.model)
    for i in range(len(q)):
        u = np.array([60.0, 0.3, -0.2, 0.1, 1.0, -0.5]) + rng.normal(size=6) * 0.1
        dist = rng.normal(size=6) * 0.1
        plant.set_payload(pay[i])
        x_ref, v_ref = plant.integrate(q[i], qd[i], u, dist, 5e-4, 20)
        p = np.r_[model_params(cfg.model), pay[i]]
        x, v = q[i].copy(), qd[i].copy()
        lib.ag_integrate(ffi.from_buffer("double[]", p), ffi.from_buffer("double[]", x), ffi.from_buffer("double[]", v),
                         ffi.from_buffer("double[]", u), ffi.from_buffer("double[]", dist), 5e-4, 20)  # fmt: skip
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-11)


def test_missing_compiler_is_a_one_line_error(monkeypatch, tmp_path):
    from aerogs_cli.core.toolchain import compiler

    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(CompilerError, match="no C compiler") as info:
        compiler()
    assert "\n" not in str(info.value)
    assert info.value.exit_code == 2


# --------------------------------------------------------------------------------------
# the C law against the Python law, on the quick design


@pytest.fixture(scope="module")
def design(tmp_path_factory):
    """The quick design, validated (a law is read only from a validated design, and quick
    certifies and validates)."""
    from .helpers import invoke

    folder = tmp_path_factory.mktemp("design-quick")
    res = invoke("run", "-c", QUICK, "--artifacts", folder, "--until", "validate")
    assert res.exit_code == 0, res.output
    return folder


@pytest.fixture(scope="module")
def arts(design):
    from aerogs_cli.flight import read_design_artifacts

    return read_design_artifacts(design)


def _trajectory_states(cfg, n=600, seed=0):
    """States near the quick scenario's reference (with its payloads), plus noise."""
    from aerogs_cli.simulation import reference
    from aerogs_cli.simulation.scenario import payload_at

    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, cfg.scenario.duration, n))
    q_des, qd_des, qdd_des = reference(cfg.scenario, t)
    q = q_des + rng.normal(size=(n, 6)) * 0.02
    qd = qd_des + rng.normal(size=(n, 6)) * 0.2
    return q, qd, q_des, qd_des, qdd_des, payload_at(cfg.scenario, t)


def _tables(cfg, bc, arts):
    from aerogs_cli.flight import law_tables

    return law_tables(bc.controller, cfg.model, saturation=True, T=cfg.tune.T, dt=1 / cfg.simulate.control_rate,
                      samples_schedule=arts["samples"]["schedule"], labels=arts["clusters"]["labels"])  # fmt: skip


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _same_clusters(a, b, *, axis=-1):
    """Same clusters per row; the order may differ only between exactly tied distances
    (two clusters can share a schedule centroid), which the weights then show equal."""
    np.testing.assert_array_equal(np.sort(a, axis=axis), np.sort(b, axis=axis))


@pytest.mark.parametrize("lookup", ["dynamics", "samples", "centroids"])
@pytest.mark.parametrize("name", ["scheduled", "hard-switch"])
def test_c_law_equals_python_law(cfg, arts, lookup, name):
    """Same clusters, Q to 1e-12 (double) and 1e-4 (float) relative to the largest |Q|."""
    from aerogs_cli.flight import CDesign, CompiledLaw, load_runtime
    from aerogs_cli.design.folder import design_of

    c = cfg.model_copy(update={"scheduler": cfg.scheduler.model_copy(update={"lookup": lookup})})
    bc = design_of(**arts).controller(name, c)
    tab = _tables(c, bc, arts)
    assert tab.lookup.mode == lookup
    x = _trajectory_states(c)
    keep = ~_boundary_tie(bc.controller.lookup, x)
    assert keep.sum() >= 200
    x = [a[keep] for a in x]
    ref = bc.controller.batch(*x)
    got = CompiledLaw(CDesign(tab)).batch(*x)
    _same_clusters(got.clusters, ref.clusters)
    assert _rel(got.Q, ref.Q) < 1e-12
    assert np.max(np.abs(got.weights - ref.weights)) < 1e-12
    flt = CompiledLaw(CDesign(tab, load_runtime("float"))).batch(*x)
    same = (np.sort(flt.clusters, axis=1) == np.sort(ref.clusters, axis=1)).all(axis=1)
    assert same.mean() > 0.99
    assert _rel(flt.Q[same], ref.Q[same]) < 1e-4


def _boundary_tie(lookup, x):
    """Rows whose k-th and (k+1)-th nearest clusters are tied to rounding (1e-9 relative):
    which one is blended is then decided by rounding or k-d tree order in the Python
    lookup.  The quick design has such ties on its scenario: two clusters with one
    schedule centroid, and a 0.25 kg payload midway between the 0.1 and 0.4 kg samples."""
    from aerogs_cli.design.sampling import schedule_vector

    q, qd, *_, pay = x
    z = lookup.normalise(schedule_vector(q, qd, pay))
    if not lookup.kind.needs_samples:
        pts, lab = np.asarray(lookup.centroid_points), np.arange(lookup.n_clusters)
    else:
        pts, lab = lookup.normalise(lookup.training[0]), np.asarray(lookup.training[1])
    d = np.sqrt(((z[:, None, :] - pts[None]) ** 2).sum(axis=2))
    per = np.full((len(z), lookup.n_clusters), np.inf)
    for c in range(lookup.n_clusters):
        if np.any(lab == c):
            per[:, c] = d[:, lab == c].min(axis=1)
    per = np.sort(per, axis=1)
    k = lookup.k
    if k >= per.shape[1]:
        return np.zeros(len(z), bool)
    return np.abs(per[:, k] - per[:, k - 1]) <= 1e-9 * per[:, k]


def test_exhaustive_scan_gives_the_same_clusters(cfg, arts):
    """A frontier of 2 nodes forces the scan of every sample: same answer as best-first."""
    from aerogs_cli.flight import CDesign, CompiledLaw, CFlightController, load_runtime
    from aerogs_cli.design.folder import design_of

    bc = design_of(**arts).controller("scheduled", cfg)
    tab = _tables(cfg, bc, arts)
    x = _trajectory_states(cfg, n=200, seed=1)
    best = CompiledLaw(CDesign(tab)).batch(*x)
    tiny = CDesign(tab, load_runtime("double", heap_max=2))
    scan = CompiledLaw(tiny).batch(*x)
    np.testing.assert_array_equal(scan.clusters, best.clusters)
    np.testing.assert_allclose(scan.weights, best.weights, rtol=0, atol=1e-15)
    fc = CFlightController(tiny)
    fc.step(*(a[0] for a in x))
    diag = fc.diagnostics()
    assert diag["exhaustive"] == 1 and diag["visited"] == tab.lookup.labels.size


def test_joint_factors_merged_outward_equal_the_scan_on_grid_points_midpoints_and_outside(cfg, arts):
    """The one-value factors (each joint angle) are ranked by merging outward from the
    key; on the awkward keys (exactly a grid value, exactly midway between two, below
    the lowest, above the highest) the answer is the full scan's, distances included."""
    from aerogs_cli.flight import CDesign, CompiledLaw, load_runtime
    from aerogs_cli.design.folder import design_of

    bc = design_of(**arts).controller("scheduled", cfg)
    tab = _tables(cfg, bc, arts)
    grid = np.unique(arts["samples"]["q"][:, 4])
    assert len(grid) >= 5
    mids = 0.5 * (grid[:-1] + grid[1:])
    awkward = np.concatenate([grid, mids, [grid[0] - 0.3, grid[-1] + 0.3]])
    x = [a.copy() for a in _trajectory_states(cfg, n=len(awkward), seed=3)]
    rng = np.random.default_rng(4)
    x[0][:, 4] = awkward
    x[0][:, 5] = rng.permutation(awkward)
    best = CompiledLaw(CDesign(tab)).batch(*x)
    scan = CompiledLaw(CDesign(tab, load_runtime("double", heap_max=2))).batch(*x)
    np.testing.assert_array_equal(best.clusters, scan.clusters)
    np.testing.assert_array_equal(best.weights, scan.weights)


def test_c_step_equals_flight_controller(cfg, arts):
    """The exported step (filter, law, actuation) against FlightController over a sequence."""
    from aerogs_cli.flight import CDesign, CFlightController, load_runtime
    from aerogs_cli.airframe.actuation import Actuation
    from aerogs_cli.design.online import FlightController
    from aerogs_cli.design.folder import design_of

    bc = design_of(**arts).controller("scheduled", cfg)
    tab = _tables(cfg, bc, arts)
    py = FlightController(bc.controller, Actuation(cfg.model), cfg.tune.T, 1 / cfg.simulate.control_rate)
    cd = CFlightController(CDesign(tab))
    cf = CFlightController(CDesign(tab, load_runtime("float")))
    x = _trajectory_states(cfg, n=300, seed=2)
    worst_d = worst_f = 0.0
    for i in range(len(x[0])):
        args = [a[i] for a in x]
        a, b, f = py.step(*args), cd.step(*args), cf.step(*args)
        _same_clusters(b.clusters, a.clusters)
        assert b.saturated == a.saturated
        worst_d = max(worst_d, _rel(np.r_[b.rotor_thrusts, b.joint_torques], np.r_[a.rotor_thrusts, a.joint_torques]))
        if np.array_equal(np.sort(f.clusters), np.sort(a.clusters)):
            worst_f = max(worst_f, _rel(np.r_[f.rotor_thrusts, f.joint_torques], np.r_[a.rotor_thrusts, a.joint_torques]))
    assert worst_d < 1e-12
    assert worst_f < 1e-4


# --------------------------------------------------------------------------------------
# the compiled closed loop against the Python/Pinocchio loop


@pytest.mark.parametrize("name", ["scheduled", "computed-torque", "global", "scheduled-c"])
def test_compiled_loop_equals_pinocchio_loop(cfg, arts, name):
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.simulation import simulate

    bc = design_of(**arts).controller(name, cfg)
    sc = cfg.scenario.model_copy(update={"duration": 1.5})
    runs = {}
    for engine in ("python", "compiled"):
        sim = cfg.simulate.model_copy(update={"engine": engine, "noise_q": 1e-3, "noise_qd": 1e-2, "delay_steps": 1})
        runs[engine] = simulate(cfg.model, bc.controller, sc, sim, k=max(bc.k, 1), T=cfg.tune.T)
    a, b = runs["compiled"], runs["python"]
    assert np.max(np.abs(a.q - b.q)) < 1e-9
    assert np.max(np.abs(a.qd - b.qd)) < 1e-8
    assert _rel(a.rotor_thrust, b.rotor_thrust) < 1e-9
    _same_clusters(a.neighbors, b.neighbors)
    np.testing.assert_array_equal(a.saturated, b.saturated)


def test_compiled_monte_carlo_equals_python(cfg, arts):
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.validation.checks import mc_scenarios, monte_carlo

    bc = design_of(**arts).controller("scheduled", cfg)
    scen = mc_scenarios(cfg, 3, 1.0, 5)
    out = {}
    for engine in ("python", "compiled"):
        c = cfg.model_copy(update={"simulate": cfg.simulate.model_copy(update={"engine": engine})})
        out[engine] = monte_carlo(c, bc, scen, n_jobs=1)
    np.testing.assert_allclose(out["compiled"].rmse, out["python"].rmse, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(out["compiled"].diverged, out["python"].diverged)


def test_compiled_divergence_is_reported_like_python(cfg, arts):
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.core.errors import DivergenceError
    from aerogs_cli.simulation import simulate

    bc = design_of(**arts).controller("scheduled", cfg)
    errs = []
    for engine in ("python", "compiled"):
        sim = cfg.simulate.model_copy(update={"engine": engine, "disturbance": (0, 0, 0, 0, 80.0, 0),
                                              "disturbance_end": 3.0, "divergence_error": 0.5})  # fmt: skip
        with pytest.raises(DivergenceError) as info:
            simulate(cfg.model, bc.controller, cfg.scenario, sim, k=bc.k, T=cfg.tune.T)
        errs.append(info.value)
    assert errs[0].time == errs[1].time
    assert str(errs[0]).split(" (")[0] == str(errs[1]).split(" (")[0]
    np.testing.assert_allclose(errs[0].state, errs[1].state, atol=1e-9)


# --------------------------------------------------------------------------------------
# aerogs export


CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]


def _run_example(folder, precision):
    import subprocess

    from aerogs_cli.core.toolchain import compiler

    exe = folder / f"example-{precision}"
    flags = ["-DAEROGS_FLOAT"] if precision == "float" else []
    subprocess.run([*compiler(), *CFLAGS, *flags, "-o", str(exe), str(folder / "example.c"), str(folder / "aerogs.c"),
                    "-lm"], check=True, capture_output=True, text=True)  # fmt: skip
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()
    first = out[0].split()
    return np.array([float(v) for v in first[3:7] + first[8:10]])


def test_export_compiles_pedantic_and_example_matches_python(cfg, pipeline, tmp_path):
    """`aerogs export` of a certified design: both builds compile with -Werror -pedantic;
    example.c's thrusts equal Python's (tests/certified.toml has quick's model, rates and T)."""
    import json

    from aerogs_cli.flight.example import EXAMPLE_INPUT
    from aerogs_cli.flight.export import EXPORT_SCHEMA
    from aerogs_cli.airframe.actuation import Actuation
    from aerogs_cli.design.online import FlightController
    from aerogs_cli.design.folder import design_of

    from .helpers import invoke

    out = tmp_path / "export"
    design = pipeline
    res = invoke("export", "--design", design, "--out", out)
    assert res.exit_code == 0, res.output
    assert "labels" in res.output and "tables, total" in res.output
    assert sorted(p.name for p in out.iterdir()) == ["aerogs.c", "aerogs.h", "aerogs_tables.json", "example.c"]
    src = (out / "aerogs.c").read_text()
    assert "malloc" not in src and "#include <stdio.h>" not in src
    doc = json.loads((out / "aerogs_tables.json").read_text())
    assert doc["schema_version"] == EXPORT_SCHEMA and doc["lookup"] == cfg.scheduler.lookup

    from aerogs_cli.flight import read_design_artifacts

    bc = design_of(**read_design_artifacts(design)).controller("scheduled", cfg)
    iu = np.triu_indices(6)
    np.testing.assert_array_equal(np.asarray(doc["M_hat"]), bc.controller.design.M_hat[:, iu[0], iu[1]])
    assert doc["packed"]
    fc = FlightController(bc.controller, Actuation(cfg.model), cfg.tune.T, 1 / cfg.simulate.control_rate)
    s = fc.step(*(np.asarray(EXAMPLE_INPUT[k]) for k in ("q", "qd", "q_des", "qd_des", "qdd_des", "payload")))
    ref = np.r_[s.rotor_thrusts, s.joint_torques]
    assert _rel(_run_example(out, "double"), ref) < 1e-12
    assert _rel(_run_example(out, "float"), ref) < 1e-4


def test_export_without_compiler_and_simulate_without_compiler(design, pipeline, tmp_path, monkeypatch):
    """The export itself needs no compiler; the compiled engine, with nothing in the cache
    (a cached build is used without a compiler: tests/test_faults.py), fails with one line, exit 2."""
    from .helpers import copy_folder, invoke, one_line

    monkeypatch.setenv("CC", str(tmp_path / "no-cc"))
    monkeypatch.setenv("AEROGS_CACHE", str(tmp_path / "empty-cache"))
    res = invoke("export", "--design", pipeline, "--out", tmp_path / "e")
    assert res.exit_code == 0, res.output
    folder = copy_folder(design, tmp_path / "arts")
    line = one_line(invoke("simulate", "-c", QUICK, "--artifacts", folder))
    assert "no C compiler" in line and "no-cc" in line


@pytest.mark.parametrize("K", [1, 2, 3, 4, 255, 256, 350, 511, 512, 32767])
def test_packed_labels_decode_to_the_labels(K):
    """label_bits-bit fields, little-endian, all ones for no sample: decoded as the C
    reader does (three bytes at bit // 8, shifted by bit % 8), every value comes back."""
    from aerogs_cli.flight.lookup import LookupTables

    rng = np.random.default_rng(K)
    labels = rng.integers(-1, K, size=1001).astype(np.int16)
    labels[:3] = [-1, K - 1, 0]
    z = np.zeros(1)
    lk = LookupTables(mode="dynamics", searches="samples", k=1, eps=1e-6, n_clusters=K, key_source=z, key_low=z, key_span=z,
                      key_weight=z, centroids=z, group_values=[], key_group=z, key_column=z, labels=labels,
                      n_samples=len(labels))  # fmt: skip
    b = lk.label_bits
    assert 2**b - 1 >= K  # room for every cluster and the "none" value
    packed = lk.packed_labels()
    assert packed.dtype == np.uint8 and len(packed) == -(-len(labels) * b // 8) + 2
    bit = np.arange(len(labels)) * b
    p = packed.astype(np.uint32)
    word = p[bit >> 3] | (p[(bit >> 3) + 1] << 8) | (p[(bit >> 3) + 2] << 16)
    v = (word >> (bit & 7)) & ((1 << b) - 1)
    np.testing.assert_array_equal(np.where(v == (1 << b) - 1, -1, v), labels)


# --------------------------------------------------------------------------------------
# the table-driven rigid-body path (model tables + C RNEA/CRBA/ABA) against the generated one


@pytest.mark.parametrize("name", ["scheduled", "computed-torque"])
def test_table_path_loop_equals_generated_loop(cfg, arts, name):
    """The same closed loop with plant (ABA), gravity online and computed torque from the
    paper airframe's model tables instead of the generated dynamics."""
    from aerogs_cli.flight.closed_loop import simulate_compiled
    from aerogs_cli.flight.model_tables import paper_tables
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.simulation.simulator import batch_inputs

    bc = design_of(**arts).controller(name, cfg)
    assert name != "scheduled" or bc.controller.design.gravity_online
    sim = cfg.simulate.model_copy(update={"engine": "compiled", "noise_q": 1e-3, "noise_qd": 1e-2, "delay_steps": 1})
    inp = batch_inputs([cfg.scenario], sim, [3])
    runs = [simulate_compiled(cfg.model, bc.controller, inp, sim, k=max(bc.k, 1), T=cfg.tune.T, model_tables=mt)[0]
            for mt in (None, paper_tables(cfg.model))]  # fmt: skip
    gen, tab = runs
    assert np.max(np.abs(tab.q - gen.q)) <= 1e-10
    assert np.max(np.abs(tab.qd - gen.qd)) <= 1e-9
    assert _rel(tab.u, gen.u) <= 1e-10
    np.testing.assert_array_equal(tab.neighbors, gen.neighbors)


def test_c_actuation_with_six_rotors_equals_minimum_norm_allocation(cfg, arts):
    """r = 6 coplanar rotors: thrusts = clip(A^+ [T, tau_B]), applied wrench A thrusts."""
    import dataclasses

    from aerogs_cli.flight import CDesign, CFlightController
    from aerogs_cli.airframe.actuation import Actuation
    from aerogs_cli.design.online import FlightController
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.airframe import inputs_from_force

    bc = design_of(**arts).controller("scheduled", cfg)
    ang = np.pi / 6 + np.pi / 3 * np.arange(6)
    pos = 0.4 * np.column_stack([np.cos(ang), np.sin(ang)])
    spin = np.where(np.arange(6) % 2 == 0, 1.0, -1.0)
    A = np.vstack([np.ones(6), pos[:, 1], -pos[:, 0], -spin * 0.016])
    P = np.linalg.pinv(A)
    tab = dataclasses.replace(_tables(cfg, bc, arts), alloc=A, alloc_inv=P, thrust_max=12.0)
    fc = CFlightController(CDesign(tab))
    py = FlightController(bc.controller, Actuation(cfg.model, saturation=True), cfg.tune.T, 1 / cfg.simulate.control_rate)
    states = _trajectory_states(cfg, n=200, seed=4)
    saturated = 0
    for i in range(200):
        row = [a[i] for a in states]
        c, p = fc.step(*row), py.step(*row)
        u = inputs_from_force(row[0][None], p.Q[None])[0]
        raw = P @ u[:4]
        want = np.clip(raw, tab.thrust_min, tab.thrust_max)
        saturated += bool(np.any(raw != want))
        np.testing.assert_allclose(c.rotor_thrusts, want, rtol=0, atol=1e-12 * np.max(np.abs(want)))
        np.testing.assert_allclose(c.u[:4], A @ want, rtol=0, atol=1e-11 * np.max(np.abs(A @ want)))
    assert 0 < saturated < 200  # both branches seen
