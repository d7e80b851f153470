"""The k-d tree lookup (``flight/tree.py``, ``c/lookup_tree.inc``): the C samples vote of a
design whose joints are a space-filling design, not a product grid.

Synthetic designs on the 3-joint arm of tests/arm3.toml (n = 7): random joint points (no
product grid) times a few payload masses, labels from spatially coherent random
clusters, several k.  Against two independent computations:

* the best-first C lookup over the same tables (the joint points as one factor): the same
  weights to the bit, the same clusters and Q except at exact ties, in both precisions;
* the Python ScheduleLookup (cKDTree): the same clusters, weights within 1e-12 (double);

on states inside the joint box, outside it, exactly on samples and with off-slice
payloads.  The tables: every node's box holds its points and its children, the leaves
partition the points, the permuted labels are the samples' own; the search never forms
more distances than there are samples.  The export picks the tree for such a design and
its code compiles with ``-std=c99 -pedantic -Wall -Wextra -Werror`` in both precisions.
"""

from __future__ import annotations

import dataclasses
import subprocess

import numpy as np
import pytest

from aerogs_cli.core.config import load_config
from aerogs_cli.core.errors import CompilerError

from .conftest import ROOT

N = 7
MASSES = (0.0, 0.01, 0.025, 0.05)
DIMS = 0.05


@pytest.fixture(scope="module")
def af():
    from aerogs_cli.airframe import airframe

    return airframe(load_config(ROOT / "tests" / "arm3.toml"))


def _runtime(precision="double"):
    from aerogs_cli.flight import load_runtime

    try:
        return load_runtime(precision, n=N)
    except CompilerError as exc:
        pytest.skip(f"no C runtime: {exc}")


def _design(af, *, P=150, K=5, k=2, seed=0):
    """(ScheduleLookup, LawTables) of a synthetic design: P random joint points x the masses."""
    from aerogs_cli.design.schedule import schedule_vector
    from aerogs_cli.design.scheduler import ScheduleLookup
    from aerogs_cli.flight.tables import law_tables
    from aerogs_cli.laws.base import ComputedTorque

    rng = np.random.default_rng(seed)
    joints = rng.uniform(-0.4, 0.4, (P, 3))
    S = len(MASSES)
    q = np.zeros((P * S, N))
    q[:, 4:] = np.repeat(joints, S, axis=0)
    pay = np.column_stack([np.tile(MASSES, P), np.full((P * S, 3), DIMS)])
    sched = schedule_vector(q, np.zeros_like(q), pay)
    centres = np.column_stack([rng.uniform(-0.4, 0.4, (K, 3)), rng.uniform(0, 0.25, K)])
    feat = np.column_stack([sched[:, :3], np.sqrt(pay[:, 0])])
    labels = np.argmin(((feat[:, None] - centres[None]) ** 2).sum(axis=2), axis=1)
    labels[:K] = np.arange(K)  # every cluster has samples
    lo, hi = sched.min(axis=0), sched.max(axis=0)
    lk = ScheduleLookup(lo, hi, np.zeros((K, 2 * N)), [1.0] * 12, lookup="dynamics", k=k, eps=1e-3,
                        samples_schedule=sched, labels=labels, n_candidates=8)  # fmt: skip
    base = law_tables(ComputedTorque(af, 12.0), af, saturation=True, T=0.02, dt=1 / 400)

    def spd(scale):
        A = rng.normal(size=(K, N, N))
        return scale * (np.einsum("kij,klj->kil", A, A) / N + np.eye(N))

    from aerogs_cli.flight.lookup import lookup_tables

    tab = lookup_tables(lk, samples_schedule=sched, labels=labels)
    lt = dataclasses.replace(base, kind="scheduled", M_hat=spd(0.3), N_hat=rng.normal(size=(K, N)), Kp=spd(40.0),
                             Kd=spd(6.0), gravity_online=True, lookup=tab, ct_gains=(0.0, 0.0))  # fmt: skip
    return lk, lt, sched


def _states(sched, B=400, seed=1):
    """Inside and outside the joint box, exactly on samples, on and off the slices' masses."""
    rng = np.random.default_rng(seed)
    q = np.column_stack([1.0 + rng.normal(size=B) * 0.1, rng.uniform(-0.3, 0.3, (B, 3)), rng.uniform(-0.6, 0.6, (B, 3))])
    on = rng.choice(len(sched), B // 8, replace=False)
    q[: B // 8, 4:] = sched[on, :3]  # exactly on a training point
    q[B // 8 : B // 4, 4:] += np.sign(q[B // 8 : B // 4, 4:]) * 1.5  # far outside the box
    mass = np.where(rng.uniform(size=B) < 0.5, rng.choice(MASSES, B), rng.uniform(0.0, 0.08, B))
    pay = np.column_stack([mass, np.full((B, 3), DIMS)])
    qd = rng.normal(size=(B, N)) * 0.5
    return q, qd, q + rng.normal(size=(B, N)) * 0.05, qd + rng.normal(size=(B, N)) * 0.1, rng.normal(size=(B, N)), pay


CASES = [dict(P=150, K=5, k=2, seed=0), dict(P=97, K=7, k=3, seed=2), dict(P=40, K=3, k=1, seed=3),
         dict(P=200, K=4, k=4, seed=4)]  # fmt: skip


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("precision", ["double", "float"])
def test_tree_lookup_equals_best_first_to_the_bit(af, case, precision):
    from aerogs_cli.flight import CDesign, CompiledLaw

    _, lt, sched = _design(af, **case)
    assert not lt.lookup.bounded_supported and lt.lookup.group_values[0].shape == (case["P"], 3)
    x = _states(sched)
    rt = _runtime(precision)
    tree_design = CDesign(lt, rt, bounded=True)
    assert type(tree_design.bounded_tables).__name__ == "TreeTables"
    best = CompiledLaw(CDesign(lt, rt)).batch(*x)
    tree = CompiledLaw(tree_design).batch(*x)
    np.testing.assert_array_equal(tree.weights, best.weights)
    same = (tree.clusters == best.clusters).all(axis=1)
    assert same.mean() >= 0.99, np.flatnonzero(~same)
    np.testing.assert_array_equal(tree.Q[same], best.Q[same])


@pytest.mark.parametrize("case", CASES)
def test_tree_lookup_equals_the_python_lookup(af, case):
    from aerogs_cli.design.schedule import schedule_vector
    from aerogs_cli.flight import CDesign, CompiledLaw

    from .test_compiled import _boundary_tie

    lk, lt, sched = _design(af, **case)
    x = _states(sched)
    keep = ~_boundary_tie(lk, x)
    assert keep.sum() > 300
    x = [a[keep] for a in x]
    ref = lk.query(schedule_vector(x[0], x[1], x[5]))
    got = CompiledLaw(CDesign(lt, _runtime(), bounded=True)).batch(*x)
    np.testing.assert_array_equal(got.clusters, ref.clusters)
    np.testing.assert_allclose(got.weights, ref.weights, rtol=0, atol=1e-12)


def test_tree_tables_partition_the_points_and_keep_the_samples_labels(af):
    from aerogs_cli.flight.tree import tree_tables, visit_bound

    _, lt, _ = _design(af, P=150)
    lk = lt.lookup
    tt = tree_tables(lk, leaf_size=4)
    pts, m = tt.lookup.group_values[0], 3
    node, box = tt.node, tt.box
    leaves = node[node[:, 1] > 0]
    covered = np.concatenate([np.arange(f, f + c) for f, c in leaves])
    np.testing.assert_array_equal(np.sort(covered), np.arange(len(pts)))  # every point in one leaf
    assert leaves[:, 1].max() <= 4

    def points_of(i):
        f, c = node[i]
        return pts[f : f + c] if c else np.concatenate([points_of(f), points_of(f + 1)])

    for i in range(len(node)):
        p = points_of(i)
        np.testing.assert_array_equal(box[i, :m], p.min(axis=0))
        np.testing.assert_array_equal(box[i, m:], p.max(axis=0))
    # the permuted table: point p (leaf order) in slice s has the label of that sample
    old = {tuple(v): i for i, v in enumerate(lk.group_values[0])}
    S = tt.n_slices
    orig = np.asarray(lk.labels).reshape(len(pts), S)
    for p in range(len(pts)):
        np.testing.assert_array_equal(tt.slice_labels[p * S : (p + 1) * S], orig[old[tuple(pts[p])]])
    np.testing.assert_array_equal(tt.lookup.labels, tt.slice_labels)
    b = visit_bound(tt)
    assert (b.samples, b.points, b.nodes) == (150 * S, 150, len(node)) and b.stack == tt.depth + 1


def test_tree_search_forms_at_most_every_sample_once(af):
    from aerogs_cli.flight import CDesign, CompiledLaw

    _, lt, sched = _design(af, P=150, K=5, k=2)
    x = _states(sched, B=200)
    d = CDesign(lt, _runtime(), bounded=True)
    law = CompiledLaw(d)
    out = d.runtime.ffi.new("long[3]")
    worst = 0
    for i in range(0, 200, 5):  # one state per batch: visited is the last lookup's
        law.batch(*(a[i : i + 1] for a in x))
        d.runtime.lib.ag_state_diagnostics(law._work, out)
        assert 0 < out[0] <= len(sched) and out[2] == 0
        worst = max(worst, out[0])
    assert worst < len(sched)  # and it prunes


def test_space_filling_design_exports_the_tree_and_compiles_strictly(af, tmp_path):
    from aerogs_cli.core.toolchain import compiler
    from aerogs_cli.flight import CDesign, CFlightController
    from aerogs_cli.flight.example import example_input
    from aerogs_cli.flight.export import export_tables

    _, lt, _ = _design(af)
    out = export_tables(lt, tmp_path / "export")
    header, source = (out.folder / "aerogs.h").read_text(), (out.folder / "aerogs.c").read_text()
    assert ".lookup = AEROGS_LOOKUP_TREE" in source and "ag_tree_box" in source and "#define AEROGS_N 7" in header
    assert '"samples_search":"tree"' in (out.folder / "aerogs_tables.json").read_text()
    assert out.capacities["AEROGS_HEAP_MAX"] == 1  # no best-first frontier
    x = example_input(N)
    for precision, tol in (("double", 1e-12), ("float", 1e-4)):
        flags = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2"] + (["-DAEROGS_FLOAT"] if precision == "float" else [])
        exe = tmp_path / f"example-{precision}"
        subprocess.run([*compiler(), *flags, "-o", str(exe), str(out.folder / "example.c"), str(out.folder / "aerogs.c"),
                        "-lm"], check=True, capture_output=True, text=True)  # fmt: skip
        first = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()[0].split()
        got = np.array([float(v) for v in first[3:9] + first[10:13]])  # 6 thrusts, 3 joint torques
        fc = CFlightController(CDesign(lt, _runtime(precision), bounded=True))
        s = fc.step(*(np.asarray(x[k]) for k in ("q", "qd", "q_des", "qd_des", "qdd_des", "payload")))
        ref = np.r_[s.rotor_thrusts, s.joint_torques]
        assert np.max(np.abs(got - ref)) / np.max(np.abs(ref)) < tol, precision


def test_only_one_joint_has_no_joint_block_to_try():
    """A space-filling lookup needs two joints in the key; one joint is always a product."""
    from aerogs_cli.flight.tree import tree_supported

    from aerogs_cli.flight.lookup import LookupTables

    d = 5
    lk = LookupTables(mode="dynamics", searches="samples", k=1, eps=1e-3, n_clusters=2, key_source=np.arange(d),
                      key_low=np.zeros(d), key_span=np.ones(d), key_weight=np.ones(d), centroids=np.zeros((2, d)),
                      group_values=[np.zeros((3, 1)), np.zeros((2, 4))], key_group=np.array([0, 1, 1, 1, 1], np.int32),
                      key_column=np.array([0, 0, 1, 2, 3], np.int32), labels=np.zeros(6, np.int16), n_samples=6)  # fmt: skip
    assert not tree_supported(lk)
