"""The flight computer target: Cortex-M7 build, emulator, and the bounded lookup it flies.

* The bounded lookup (x86 runtime, always run): the same clusters, weights and Q to the
  bit as the best-first lookup on grid values, midpoints, outside the grid and random
  states; the same clusters as the Python ScheduleLookup (away from exact ties); its
  slice groups hold their values' labels, and the per-group radius really bounds the
  k-th distinct cluster (brute force).
* The target (when ``arm-none-eabi-gcc`` and ``unicorn`` are installed; else skipped,
  saying which is missing): the exported law cross-compiled in float and double, a few
  steps in the emulator equal to x86's (double 1e-12, float 1e-5 relative), sane
  instruction counts, the measured stack within the static bound, flash holding the
  tables; ``aerogs export --target cortex-m7`` end to end.
* Hostile inputs: no cross compiler, no emulator, an unknown target: one line, exit 2.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from aerogs_cli.core.config import load_config
from aerogs_cli.core.errors import CompilerError

from .conftest import CERTIFIED


def _missing() -> str | None:
    from aerogs_cli.flight.emulator import emulator_available

    if shutil.which("arm-none-eabi-gcc") is None:
        return "arm-none-eabi-gcc not installed (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi)"
    return emulator_available()


needs_target = pytest.mark.skipif(_missing() is not None, reason=f"Cortex-M7 target: {_missing()}")


@pytest.fixture(scope="module")
def cfg():
    return load_config(CERTIFIED)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """sample .. simulate of the certified config (shared with other test modules)."""
    from .helpers import quick_pipeline_folder

    return quick_pipeline_folder(tmp_path_factory)


@pytest.fixture(scope="module")
def law(cfg, folder):
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.flight import read_design_artifacts
    from aerogs_cli.flight.closed_loop import c_design_for

    bc = design_of(**read_design_artifacts(folder)).controller("scheduled", cfg)
    tables = c_design_for(bc.controller, cfg.model, saturation=True, T=cfg.tune.T, dt=1 / cfg.simulate.control_rate).tables
    return bc.controller, tables


def _awkward_states(cfg, tables, n_random=400, seed=5):
    """Grid values, midpoints, outside the grid (both joints), and random envelope states."""
    from aerogs_cli.flight.target_check import random_states

    x = random_states(cfg.envelope, n_random, seed)
    lk = tables.lookup
    # the joint factors' values back in radians (key = (eps - low) / span * weight)
    grid = lk.group_values[0][:, 0] / lk.key_weight[0] * lk.key_span[0] + lk.key_low[0]
    mids = 0.5 * (grid[:-1] + grid[1:])
    special = np.concatenate([grid, mids, [grid[0] - 0.3, grid[-1] + 0.3, grid[-1] + 2.0]])
    y = np.repeat(x[: len(special)], 1, axis=0).copy()
    y[:, 4] = special
    y[:, 5] = np.random.default_rng(seed).permutation(special)
    # declared payloads outside the training payloads' box (heavier, larger, none at all
    # but a size), joints inside and outside
    z = x[: 3 * len(special)].copy()
    z[:, 4] = np.tile(special, 3)
    z[: len(special), 30] *= 1.8
    z[len(special) : 2 * len(special), 31:34] *= 2.5
    z[2 * len(special) :, 30] = 0.0
    return np.concatenate([y, z, x])


def _batch(law_c, x):
    return law_c.batch(*(x[:, 6 * i : 6 * i + 6] for i in range(5)), x[:, 30:34])


@pytest.mark.parametrize("precision", ["double", "float"])
def test_bounded_lookup_equals_best_first_to_the_bit(cfg, law, precision):
    from aerogs_cli.flight import CDesign, CompiledLaw, load_runtime

    _, tables = law
    assert tables.lookup.bounded_supported
    x = _awkward_states(cfg, tables)
    rt = load_runtime(precision)
    best = _batch(CompiledLaw(CDesign(tables, rt)), x)
    bounded = _batch(CompiledLaw(CDesign(tables, rt, bounded=True)), x)
    # the same distances to the bit; at exactly equal distances (a tie among the k, or
    # between the k-th and the next) either cluster is right and the two searches may
    # take different ones (the blend then differs); ties are rare, more so in double
    np.testing.assert_array_equal(bounded.weights, best.weights)
    same = (bounded.clusters == best.clusters).all(axis=1)
    assert same.mean() >= (0.99 if precision == "float" else 0.995), np.flatnonzero(~same)
    np.testing.assert_array_equal(bounded.Q[same], best.Q[same])


def test_bounded_lookup_equals_the_python_lookup(cfg, law):
    """Same clusters as ScheduleLookup (rows with an exact k-th/(k+1)-th tie excluded)."""
    from aerogs_cli.flight import CDesign, CompiledLaw

    from .test_compiled import _boundary_tie

    controller, tables = law
    x = _awkward_states(cfg, tables)
    args = [x[:, 6 * i : 6 * i + 6] for i in range(5)] + [x[:, 30:34]]
    keep = ~_boundary_tie(controller.lookup, args)
    assert keep.sum() > 300
    ref = controller.batch(*(a[keep] for a in args))
    got = _batch(CompiledLaw(CDesign(tables, bounded=True)), x[keep])
    np.testing.assert_array_equal(np.sort(got.clusters, axis=1), np.sort(ref.clusters, axis=1))
    by = np.take_along_axis
    np.testing.assert_allclose(by(got.weights, np.argsort(got.clusters, 1), 1),
                               by(ref.weights, np.argsort(ref.clusters, 1), 1), rtol=0, atol=1e-12)  # fmt: skip


def _box(values, r):
    v = np.sort(values)
    return int((np.searchsorted(v, v + 2.0 * r * (1 + 1e-3), side="right") - np.arange(len(v))).max())


def test_slice_radius_bounds_the_kth_cluster_of_every_slice(law):
    """Brute force on random joint keys in the grid's box: in every slice the k-th nearest
    distinct cluster is nearer than the slice's radius (the bound the lookup prunes by)."""
    from aerogs_cli.flight.bounded import bounded_tables, visit_bound

    _, tables = law
    lk = tables.lookup
    bt = bounded_tables(lk)
    J, sf = bt.n_joint_factors, bt.slice_factor
    vals = [lk.group_values[g][:, 0] for g in range(J)]
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(v.min(), v.max(), 300) for v in vals])
    q = np.vstack([q, np.array(np.meshgrid(*vals)).reshape(J, -1).T])  # and every grid point
    pts = np.array(np.meshgrid(*vals, indexing="ij")).reshape(J, -1).T
    d2 = ((q[:, None, :] - pts[None]) ** 2).sum(axis=2)
    stride = lk.group_stride
    flat_j = sum(np.meshgrid(*[np.arange(len(v)) * stride[g] for g, v in enumerate(vals)], indexing="ij")).reshape(-1)
    flat_g = sum(np.meshgrid(*[np.arange(len(v)) * bt.joint_stride[g] for g, v in enumerate(vals)],
                             indexing="ij")).reshape(-1)  # fmt: skip
    # every value of the slice factor has the labels of its slice group, and groups differ
    for p in range(len(bt.slice_of_value)):
        np.testing.assert_array_equal(lk.labels[flat_j + p * (stride[sf] if sf >= 0 else 0)],
                                      bt.slice_labels[flat_g + bt.slice_of_value[p]])  # fmt: skip
    grids = np.stack([bt.slice_labels[flat_g + s] for s in range(bt.n_slices)])
    assert len(np.unique(grids, axis=0)) == bt.n_slices == len(np.unique(bt.slice_of_value))
    for p in range(bt.n_slices):
        lab = bt.slice_labels[flat_g + p]
        per = np.stack([d2[:, lab == c].min(axis=1) for c in np.unique(lab[lab >= 0])], axis=1)
        if per.shape[1] < lk.k:
            assert bt.radius2[p] >= 1e29
            continue
        kth = np.sort(per, axis=1)[:, lk.k - 1]
        assert np.all(kth < bt.radius2[p]), p
    vb = visit_bound(lk, bt)
    assert vb.samples <= vb.n_slices * vb.n_joint and vb.slices == vb.n_slices
    # the disk is tighter than the box of the same radius (a corner cell left out)
    w = [min(len(lk.group_values[g]), _box(lk.group_values[g][:, 0], vb.radius)) for g in range(J)]
    assert vb.samples <= vb.n_slices * int(np.prod(w))


@pytest.mark.parametrize("column", [4, 5, 30, 31, 33])
def test_bounded_lookup_returns_on_a_non_finite_key(cfg, law, column):
    """A NaN or infinite joint angle or payload entry: the lookup returns (every loop is
    bounded by the tables' sizes, whatever the comparisons give) with clusters of the
    design, from a reset state and after finite steps."""
    from aerogs_cli.flight import CDesign, CompiledLaw

    _, tables = law
    x = _awkward_states(cfg, tables)[:6].copy()
    for bad in (np.nan, np.inf, -np.inf):
        y = x.copy()
        y[1::2, column] = bad
        for precision in ("double", "float"):
            from aerogs_cli.flight import load_runtime

            out = _batch(CompiledLaw(CDesign(tables, load_runtime(precision), bounded=True)), y)
            assert np.all((out.clusters >= 0) & (out.clusters < tables.lookup.n_clusters))


def test_the_list_margin_is_one_value_and_the_group_boxes_hold_their_values(law):
    """bounded.OUT_MARGIN is the C lookup's AG_OUT_MARGIN; the values are stored group by
    group, each inside its group's box (the box's distance bounds the group's term)."""
    import re

    from aerogs_cli.flight.bounded import OUT_MARGIN, bounded_tables
    from aerogs_cli.flight.build import C_DIR

    text = (C_DIR / "lookup_bounded.inc").read_text()
    assert float(re.search(r"#define AG_OUT_MARGIN AG_LIT\(([0-9.eE+-]+)\)", text).group(1)) == OUT_MARGIN
    lk = law[1].lookup
    bt = bounded_tables(lk)
    start, vals, box = bt.member_start, bt.slice_values(lk), bt.slice_box(lk)
    np.testing.assert_array_equal(np.sort(bt.value_order), np.arange(len(bt.slice_of_value)))
    dims = vals.shape[1]
    for s in range(bt.n_slices):
        np.testing.assert_array_equal(bt.slice_of_value[bt.value_order[start[s] : start[s + 1]]], s)
        v = vals[start[s] : start[s + 1]]
        assert len(v) and np.all(v >= box[s, :dims]) and np.all(v <= box[s, dims:])
        np.testing.assert_array_equal(v.min(axis=0), box[s, :dims])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_disk_count_is_at_least_every_disk_brute_force(seed):
    """_disk bounds the grid points within r of any centre: at least the most found over
    a dense set of centres (grid points, cell centres, random), on uneven grids."""
    from aerogs_cli.flight.bounded import _disk

    rng = np.random.default_rng(seed)
    v0 = np.sort(rng.uniform(0, 1, 9 + seed)) if seed else np.linspace(0, 1, 21)
    v1 = np.sort(rng.uniform(0, 1, 12)) if seed else np.linspace(0, 1, 21)
    centres = np.column_stack([rng.uniform(-0.2, 1.2, 4000), rng.uniform(-0.2, 1.2, 4000)])
    g = np.array(np.meshgrid(v0, v1, indexing="ij")).reshape(2, -1).T
    centres = np.vstack([centres, g, g + [0.025, 0.025]])
    for r in (0.05, 0.1, 0.2124, 0.33):
        d2 = ((centres[:, None, :] - g[None]) ** 2).sum(axis=2)
        most = int((d2 <= r * r).sum(axis=1).max())
        rows = int((np.abs(centres[:, :1] - v0[None]) <= r).sum(axis=1).max())
        points, r_rows = _disk(v0, v1, r)
        assert points >= most and r_rows >= rows, (r, points, most)
        assert points <= min(len(g), _box(v0, r) * _box(v1, r))  # never above the box


def test_visit_bound_holds_on_run_and_adversarial_states(cfg, law):
    """The count bound of each path (joints inside the box, within the margin, beyond)
    is at least the samples the C lookup visits, on awkward states and on adversarial
    ones: joint keys at grid points and cell centres, payloads halfway between payload
    values (near-ties among slice groups), outside the payload box, each from a reset
    state and in sequence."""
    from aerogs_cli.flight import CDesign
    from aerogs_cli.flight.bounded import OUT_MARGIN, bounded_tables, visit_bound
    from aerogs_cli.flight.law import CFlightController

    _, tables = law
    lk = tables.lookup
    bt = bounded_tables(lk)
    vb = visit_bound(lk, bt)
    assert vb.samples <= vb.samples_margin <= vb.samples_beyond == vb.n_slices * vb.n_joint
    assert vb.tests > 0 and vb.values == len(bt.slice_of_value)
    x = _awkward_states(cfg, tables)
    rng = np.random.default_rng(3)
    pay = x[:, 30:34]
    mid = 0.5 * (pay + pay[rng.permutation(len(pay))])  # between two states' payloads
    adv = x.copy()
    adv[:, 30:34] = mid
    grid = lk.group_values[0][:, 0] / lk.key_weight[0] * lk.key_span[0] + lk.key_low[0]
    cells = np.r_[grid, 0.5 * (grid[1:] + grid[:-1])]
    adv[:, 4] = rng.choice(cells, len(adv))
    adv[:, 5] = rng.choice(cells, len(adv))
    states = np.concatenate([x, adv])
    # the joint key's distance outside the box (weighted key units)
    kj = (states[:, 4:6] - lk.key_low[:2]) / lk.key_span[:2] * lk.key_weight[:2]
    lo = np.array([lk.group_values[g][0, 0] for g in range(2)])
    hi = np.array([lk.group_values[g][-1, 0] for g in range(2)])
    delta = np.sqrt((np.maximum(0, lo - kj) ** 2 + np.maximum(0, kj - hi) ** 2).sum(axis=1))
    for reset in (True, False):
        fc = CFlightController(CDesign(tables, bounded=True))
        seen = {"inside": 0, "margin": 0, "beyond": 0}
        for xi, di in zip(states, delta):
            if reset:
                fc.reset()
            fc.step(*(xi[6 * i : 6 * i + 6] for i in range(5)), xi[30:34])
            v = fc.diagnostics()["visited"]
            path = "inside" if di == 0 else ("margin" if di < OUT_MARGIN * 0.99 else "beyond")
            bound = {"inside": vb.samples, "margin": vb.samples_margin, "beyond": vb.samples_beyond}[path]
            assert 0 < v <= bound, (path, v, bound)
            seen[path] = max(seen[path], v)
        assert seen["inside"] > 0 and seen["beyond"] > 0, seen


def test_payload_visit_bound_holds_against_a_direct_count_and_the_c_lookup(cfg, law):
    """The branch-and-bound count (joints inside the box, payload key inside the training
    payloads' box) is at least, for random payload keys in that box, the sum computed
    directly from the exact slice terms (the disk count of radius sqrt(min(cap - ds, R^2)))
    and the samples the C lookup visits on such states; and at most visit_bound's."""
    from aerogs_cli.flight import CDesign
    from aerogs_cli.flight.bounded import _disk_table, bounded_tables, payload_visit_bound, visit_bound
    from aerogs_cli.flight.law import CFlightController

    _, tables = law
    lk = tables.lookup
    bt = bounded_tables(lk)
    bound, seen = payload_visit_bound(lk, bt, evaluations=4000)
    assert seen <= bound <= visit_bound(lk, bt).samples
    dims = np.flatnonzero(lk.key_group == bt.slice_factor)
    lo, hi = bt.key_box_low[dims], bt.key_box_high[dims]
    rng = np.random.default_rng(4)
    keys = rng.uniform(lo, hi, (3000, len(dims)))
    vals, start = bt.slice_values(lk), bt.member_start
    t = ((keys[:, None, :] - vals[None]) ** 2).sum(axis=2)
    sd = np.stack([t[:, start[s] : start[s + 1]].min(axis=1) for s in range(bt.n_slices)], axis=1)
    b = sd.argmin(axis=1)
    r2 = bt.radius2
    cap = sd[np.arange(len(keys)), b] + r2[b]
    radii, pts = _disk_table(lk, 2, float(np.sqrt(r2.max())) * 1.001)
    rad = np.sqrt(np.clip(np.minimum(cap[:, None] - sd, r2[b][:, None]), 0, None))
    per = np.where(cap[:, None] > sd, pts[np.minimum(np.searchsorted(radii, rad), len(radii) - 1)], 0)
    assert per.sum(axis=1).max() <= bound
    # the C lookup on states with the joints and the payload key inside their boxes
    x = _awkward_states(cfg, tables)
    kj = (x[:, 4:6] - lk.key_low[:2]) / lk.key_span[:2] * lk.key_weight[:2]
    jl = np.array([lk.group_values[g][0, 0] for g in range(2)])
    jh = np.array([lk.group_values[g][-1, 0] for g in range(2)])
    from aerogs_cli.flight.lookup import _key_transform

    controller = law[0]
    sched = np.column_stack([x[:, 4:6], x[:, 6:12], x[:, 30:34]])  # joints, q_dot, payload
    kp = controller.lookup.normalise(sched)[:, _key_transform(controller.lookup)[0]][:, dims]
    fc = CFlightController(CDesign(tables, bounded=True))
    n = 0
    for xi, kji, kpi in zip(x, kj, kp):
        if np.any(kji < jl) or np.any(kji > jh) or np.any(kpi < lo) or np.any(kpi > hi):
            continue
        fc.reset()
        fc.step(*(xi[6 * i : 6 * i + 6] for i in range(5)), xi[30:34])
        assert fc.diagnostics()["visited"] <= bound
        n += 1
    assert n > 50


def test_no_cross_compiler_is_one_line_naming_the_packages(monkeypatch, tmp_path):
    from aerogs_cli.flight.target import build_target

    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(CompilerError, match="gcc-arm-none-eabi and libnewlib-arm-none-eabi") as info:
        build_target(tmp_path, tmp_path / "out", "float")
    assert "\n" not in str(info.value) and info.value.exit_code == 2


def test_no_emulator_is_one_line(monkeypatch):
    import sys

    from aerogs_cli.flight import emulator

    monkeypatch.setitem(sys.modules, "unicorn", None)
    why = emulator.emulator_available()
    assert why and "unicorn" in why and "\n" not in why


def test_unknown_target_is_one_line(folder, tmp_path):
    from .helpers import invoke

    res = invoke("export", "--design", folder, "--allow-uncertified", "-o", tmp_path / "exp", "--target", "avr")
    assert res.exit_code == 2
    assert "cortex-m7" in res.output and len(res.output.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def builds(cfg, folder, tmp_path_factory):
    from aerogs_cli.design.folder import load_design
    from aerogs_cli.flight.export import ACK_MACRO, export_design
    from aerogs_cli.flight.target import build_target

    out = tmp_path_factory.mktemp("target-export") / "export"
    d = load_design(folder, allow_uncertified=True)  # the shared folder stops before validate
    res = export_design(d, out)
    ack = (ACK_MACRO,) if d.uncertified else ()
    return out, res, {p: build_target(out, out / "cortex-m7", p, defines=ack) for p in ("float", "double")}


@needs_target
@pytest.mark.parametrize("precision", ["float", "double"])
def test_target_steps_equal_x86_with_sane_counts(cfg, folder, builds, precision):
    from aerogs_cli.artifacts import read_artifact
    from aerogs_cli.flight.target_check import TOLERANCE, check_target, flight_states, random_states

    out, res, b = builds
    build = b[precision]
    sim = read_artifact(folder / "simulation.h5", "simulate")
    x = flight_states(cfg, sim, every=97)[:40]
    run = check_target(build, out, x, mode="sequence")
    assert run.max_error <= TOLERANCE[precision] and run.cluster_mismatches == 0
    assert np.all(run.instructions > 1000) and np.all(run.instructions < 200_000)
    assert np.all(run.lookup > 50) and np.all(run.lookup < run.instructions)
    assert np.all(run.stack > 64) and run.stack.max() <= build.static_stack
    reset = check_target(build, out, random_states(cfg.envelope, 20, 1), mode="reset")
    assert reset.cluster_mismatches == 0 and reset.max_error <= TOLERANCE[precision]
    tables = res.total_float if precision == "float" else res.total_double
    assert build.tables_bytes >= tables and build.flash > build.tables_bytes
    assert build.ram > 0 and build.map_file.exists() and build.elf.exists()
    assert build.stack_path[0] == "aerogs_step"


@needs_target
def test_export_target_command(folder, tmp_path):
    from .helpers import invoke

    res = invoke("export", "--design", folder, "--allow-uncertified", "-o", tmp_path / "exp", "--target", "cortex-m7",
                 "--every", "200")  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "instructions per step" in res.output and "vs x86" in res.output
    assert (tmp_path / "exp" / "cortex-m7" / "aerogs-float.elf").exists()
    assert (tmp_path / "exp" / "cortex-m7" / "aerogs-double.map").exists()


def test_flight_sources_call_trigonometry_only_through_the_bounded_macros():
    """Every sine and cosine of the flight code goes through AG_SIN / AG_COS (aerogs_math.h),
    the premise on which the static stack leaves out the libm's large-argument path."""
    import re

    from aerogs_cli.flight.build import C_DIR

    for path in sorted(C_DIR.glob("*")):
        if path.name in ("aerogs_math.h", "mu_kernel.c") or path.suffix not in (".c", ".h", ".inc"):
            continue
        text = re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)
        assert not re.search(r"\b(sin|cos|sinf|cosf|sincos|tan)\s*\(", text), path.name


@pytest.mark.parametrize("precision", ["double", "float"])
def test_bounded_trigonometry_is_the_libm_within_the_wrap_and_finite_beyond(precision, tmp_path):
    import subprocess

    from aerogs_cli.core.toolchain import compiler
    from aerogs_cli.flight.build import C_DIR

    src = tmp_path / "trig.c"
    src.write_text('#include <stdio.h>\n#include "aerogs_math.h"\n'
                   "int main(void) { const double xs[] = {0.0, -0.3, 1.5707963267948966, 3.0, -99.5, 1e4, 9.9e4, 2e5,"
                   " 1e6, -3e7, 1e300}; unsigned i;\n"
                   "for (i = 0; i < sizeof xs / sizeof xs[0]; ++i) {\n"
                   "#ifdef AEROGS_FLOAT\n const float x = (float)xs[i];\n"
                   ' printf("%d %d %.9g %.9g\\n", AG_SIN(x) == sinf(x), AG_COS(x) == cosf(x), (double)AG_SIN(x),'
                   " (double)AG_COS(x));\n"
                   "#else\n const double x = xs[i];\n"
                   ' printf("%d %d %.17g %.17g\\n", AG_SIN(x) == sin(x), AG_COS(x) == cos(x), AG_SIN(x), AG_COS(x));\n'
                   "#endif\n}\nreturn 0; }\n")  # fmt: skip
    exe = tmp_path / "trig"
    try:
        cc = compiler()
    except CompilerError as exc:
        pytest.skip(f"no C compiler: {exc}")
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"] + (["-DAEROGS_FLOAT"] if precision == "float" else [])
    subprocess.run([*cc, *flags, "-I", str(C_DIR), "-o", str(exe), str(src), "-lm"], check=True, capture_output=True)
    rows = [ln.split() for ln in subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()]
    wrap = 100.0 if precision == "float" else 1e5
    xs = [0.0, -0.3, 1.5707963267948966, 3.0, -99.5, 1e4, 9.9e4, 2e5, 1e6, -3e7, 1e300]
    for x, (same_s, same_c, s, c) in zip(xs, rows):
        if abs(x) <= wrap:  # the libm's own value, to the bit
            assert same_s == same_c == "1", x
        s, c = float(s), float(c)
        if precision == "float" and abs(x) > 3.4e38:  # inf in float: no angle
            assert np.isnan(s) and np.isnan(c)
            continue
        assert abs(s * s + c * c - 1.0) < 1e-5, x  # a sine and cosine of one angle, whatever the magnitude


def test_the_large_trigonometry_edge_is_dropped_only_below_the_libm_threshold():
    from aerogs_cli.flight.target import _prune_large_trig

    def calls():
        return {"cos": ["__ieee754_rem_pio2"], "__ieee754_rem_pio2": ["__kernel_rem_pio2", "floor"],
                "cosf": ["__ieee754_rem_pio2f"], "__ieee754_rem_pio2f": ["__kernel_rem_pio2f"]}  # fmt: skip

    src = "#define AG_TRIG_WRAP 100.0f\n#define AG_TRIG_WRAP 100000.0\n"
    c = calls()
    assert _prune_large_trig(c, src, "double") == (("__ieee754_rem_pio2", "__kernel_rem_pio2"),)
    assert c["__ieee754_rem_pio2"] == ["floor"] and c["__ieee754_rem_pio2f"] == ["__kernel_rem_pio2f"]
    c = calls()
    assert _prune_large_trig(c, src, "float") == (("__ieee754_rem_pio2f", "__kernel_rem_pio2f"),)
    for bad in ("#define AG_TRIG_WRAP 300.0f\n#define AG_TRIG_WRAP 1e6\n", "/* no bound */"):
        c = calls()
        assert _prune_large_trig(c, bad, "double") == () == _prune_large_trig(c, bad, "float")
        assert c == calls()


@needs_target
def test_static_stack_of_a_double_step_is_under_2_kb(builds):
    """The certified design's double build: the static worst case over the call graph is
    under 2 KB with the large-argument trigonometry left out (its premise tested above)."""
    _, _, b = builds
    assert b["double"].pruned and b["double"].static_stack <= 2048, (b["double"].static_stack, b["double"].stack_path)
    assert "__kernel_rem_pio2" not in b["double"].stack_path
