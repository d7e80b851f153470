"""Tables of the bounded samples lookup (``c/lookup_bounded.inc``) and its visit bound.

The training keys are a product grid (:mod:`.lookup`): ``J`` joint factors (one sorted
key column each) times "slices" (the values of the one other factor with more than one
value: the payloads; factors with one value add a constant).  The squared distance of
a key to a sample is its joint part plus its slice's term ``ds``.

Slices with the same labels at every joint grid point form one *slice group*: for
every cluster, the group's nearest sample is the one of its member with the smallest
term, so a group is searched as one slice whose term is the smallest of its members'
(exact: the joint part is the same, and a rounded sum is monotone in each term).  On
the paper design the 181 payload slices form 44 groups (light payloads share their
labels), which removes most of the slices a search with a light payload visited and
stores 44 instead of 181 label grids.  Below, "slice" means a slice group.

Per slice ``p``, :func:`bounded_tables` computes a radius ``R_p^2``: for every joint key
``q`` in the box of the joint grid, the ``k``-th nearest distinct cluster *within slice
p* is nearer than ``R_p`` (for each closed grid cell ``C``: per cluster the smallest,
over its samples, of the largest squared distance from ``C`` to the sample; the
``k``-th smallest of those; then the largest over the cells).  So once the nearest
slice ``p0`` is known, the global ``k``-th distance is below
``cap = ds(p0) + R_p0^2``: the C lookup scans only the slices with ``ds(p) < cap``
(listed once per payload), and in each only the joint grid points with
``dJ < cap - ds(p)`` (each joint factor walked outward from the key).  Outside the box,
by ``delta`` in the joints, the same argument with the box point nearest the key gives
``cap = ds(p0) + (delta + R_p0)^2`` (every slice is then tested).

:func:`visit_bound` turns that into counts for keys inside the box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lookup import LookupTables

__all__ = ["BoundedTables", "bounded_tables", "VisitBound", "visit_bound", "SLACK", "OUT_MARGIN"]

#: Relative slack on the radii (far above the float rounding of the C sums).
SLACK = 1e-4
#: Joints this far outside the grid's box (weighted key units) still use the slice list
#: (``AG_OUT_MARGIN`` of ``c/lookup_bounded.inc``; a test checks the two agree).
OUT_MARGIN = 0.05
_HUGE = 1e30


@dataclass(frozen=True)
class BoundedTables:
    """Constants of the bounded lookup.

    Attributes
    ----------
    n_joint_factors : int
    slice_factor : int
        The factor whose values are the slices (-1: one slice).
    radius2 : ndarray, shape (n_slices,)
        ``R_p^2`` of each slice group with :data:`SLACK` (inf: fewer than k clusters).
    key_box_low, key_box_high : ndarray, shape (n_key,)
        Where the lists hold (dimensions of one-value factors unbounded).
    slice_of_value : ndarray of int32, shape (values of the slice factor,)
        The slice group of each value of the slice factor (groups numbered by first value).
    joint_stride : ndarray of int32, shape (n_joint_factors,)
        Strides of the joint factors in :attr:`slice_labels` (a group's stride is 1).
    slice_labels : ndarray of int16, shape (prod joint sizes x n_slices,)
        The label of joint grid point ``i`` of group ``s`` at ``sum_j i_j joint_stride[j] + s``
        (-1: no sample); the C tables hold it as 16-bit labels (one load per visit; the
        grid's labels are bit-packed, 9 bits on the paper design).
    label_bits : int
    value_order : ndarray of int32, shape (values of the slice factor,)
        The slice factor's values sorted by their first key column (stable), the order
        the C code walks them in when the payload changes.
    """

    n_joint_factors: int
    slice_factor: int
    radius2: np.ndarray
    key_box_low: np.ndarray
    key_box_high: np.ndarray
    slice_of_value: np.ndarray
    joint_stride: np.ndarray
    slice_labels: np.ndarray
    label_bits: int
    value_order: np.ndarray

    @property
    def n_slices(self) -> int:
        return len(self.radius2)

    @property
    def reach2(self) -> float:
        """The largest ``(R_s + OUT_MARGIN)^2`` over the groups with :data:`SLACK`: a value of
        the slice factor farther than that (in its first key column alone) from the key
        cannot hold a listed group's term (``ag_slice_groups``)."""
        r = np.sqrt(np.minimum(self.radius2, _HUGE)).max()
        return float(min((r + OUT_MARGIN) ** 2 * (1.0 + SLACK) + SLACK * 1e-6, _HUGE))

    @property
    def slice_members(self) -> np.ndarray:
        """The slice group of each value in :attr:`value_order`, int32."""
        return self.slice_of_value[self.value_order].astype(np.int32)

    def slice_values(self, lk: LookupTables) -> np.ndarray:
        """The slice factor's values in :attr:`value_order`, (values, dims)."""
        if self.slice_factor < 0:
            return np.zeros((1, 1))
        return lk.group_values[self.slice_factor][self.value_order]


def _joint_grid(lk: LookupTables, J: int, base: int) -> np.ndarray:
    """Labels of one slice as an array over the joint factors' values."""
    sizes, strides = lk.group_size[:J], lk.group_stride[:J]
    idx = np.zeros(tuple(sizes), np.int64) + base
    for g in range(J):
        shape = [1] * J
        shape[g] = sizes[g]
        idx = idx + (np.arange(sizes[g]) * strides[g]).reshape(shape)
    return lk.labels[idx]


def _cell_radius2(lk: LookupTables, J: int, labels: np.ndarray) -> float:
    """Largest over the joint grid's closed cells of the k-th smallest per-cluster bound."""
    k = lk.k
    parts = []
    for g in range(J):
        v = lk.group_values[g][:, 0]
        lo, hi = (v[:-1], v[1:]) if len(v) > 1 else (v, v)
        # A[c, i]: largest squared distance from cell interval c to value i
        parts.append(np.maximum((v[None, :] - lo[:, None]) ** 2, (v[None, :] - hi[:, None]) ** 2))
    n_cells = [len(p) for p in parts]
    total = np.zeros(tuple(n_cells) + tuple(labels.shape))
    for g, a in enumerate(parts):
        shape = [1] * (2 * J)
        shape[g], shape[J + g] = a.shape
        total = total + a.reshape(shape)
    total = total.reshape(int(np.prod(n_cells)), -1)
    lab = labels.reshape(-1)
    keep = lab >= 0
    lab, total = lab[keep], total[:, keep]
    clusters = np.unique(lab)
    if len(clusters) < k:
        return np.inf
    order = np.argsort(lab, kind="stable")
    starts = np.r_[0, np.flatnonzero(np.diff(lab[order])) + 1]
    per = np.minimum.reduceat(total[:, order], starts, axis=1)  # (cells, clusters)
    kth = np.partition(per, k - 1, axis=1)[:, k - 1]
    return float(kth.max())


def bounded_tables(lk: LookupTables) -> BoundedTables:
    """The slice lists, radii and box of a samples lookup (``lk.bounded_supported``)."""
    if not lk.bounded_supported:
        raise ValueError("the bounded lookup needs leading joint factors and at most one other multi-valued factor")
    J = lk.joint_factors
    G = len(lk.group_values)
    many = [g for g in range(J, G) if len(lk.group_values[g]) > 1]
    sf = many[0] if many else -1
    n_key = len(lk.key_source)
    box_lo, box_hi = np.full(n_key, -_HUGE), np.full(n_key, _HUGE)
    for j in range(n_key):
        g = lk.key_group[j]
        if g < J or g == sf:
            col = lk.group_values[g][:, lk.key_column[j]]
            box_lo[j], box_hi[j] = col.min(), col.max()
    n_values = len(lk.group_values[sf]) if sf >= 0 else 1
    stride = int(lk.group_stride[sf]) if sf >= 0 else 0
    grids = np.stack([_joint_grid(lk, J, p * stride).reshape(-1) for p in range(n_values)])  # (values, joint points)
    _, first, inverse = np.unique(grids, axis=0, return_index=True, return_inverse=True)
    # groups numbered in the order of their first value
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    of_value = rank[inverse.reshape(-1)].astype(np.int32)
    n_slices = len(first)
    rep = np.array([np.flatnonzero(of_value == g)[0] for g in range(n_slices)])
    shape = tuple(int(x) for x in lk.group_size[:J])
    r2 = np.array([_cell_radius2(lk, J, grids[p].reshape(shape)) for p in rep])
    r2 = np.minimum(r2 * (1.0 + SLACK) + SLACK * 1e-6, _HUGE)
    labels = grids[rep].T.reshape(-1).astype(np.int16)  # joint point major, group minor
    jstride = np.ones(J, np.int64) * n_slices
    for g in range(J - 2, -1, -1):
        jstride[g] = jstride[g + 1] * shape[g + 1]
    if sf >= 0:  # sorted by the slice factor's first key column (the C walk's order)
        col0 = int(lk.key_column[np.flatnonzero(lk.key_group == sf)[0]])
        order = np.argsort(lk.group_values[sf][:, col0], kind="stable").astype(np.int32)
    else:
        order = np.zeros(1, np.int32)
    return BoundedTables(J, sf, r2, box_lo, box_hi, of_value, jstride.astype(np.int32), labels, lk.label_bits, order)


@dataclass(frozen=True)
class VisitBound:
    """Worst case of one bounded lookup with the key inside the box, by construction.

    Attributes
    ----------
    slices : int
        Slices scanned, at most (every slice whose term is below ``cap``: at most all).
    samples : int
        Samples visited, at most: ``slices`` x the joint grid points in a box of
        half-width ``R_p0`` about the key (the largest over ``p0``).
    tests : int
        Failed pruning tests, at most (two per joint-grid line entered, per level).
    n_slices, n_joint : int
        Slices and joint grid points of the design (outside the box: every slice is
        tested and at most every sample visited).
    radius : float
        Largest ``R_p`` (weighted normalised key units).
    """

    slices: int
    samples: int
    tests: int
    n_slices: int
    n_joint: int
    radius: float


def _window(values: np.ndarray, r: float) -> int:
    """Most sorted values inside any closed interval of length 2 r."""
    v = np.sort(values)
    if not np.isfinite(r):
        return len(v)
    hi = np.searchsorted(v, v + 2.0 * r, side="right")
    return int((hi - np.arange(len(v))).max())


def visit_bound(lk: LookupTables, bt: BoundedTables) -> VisitBound:
    """Counts that bound one lookup with the key inside the box (see :class:`VisitBound`)."""
    J = bt.n_joint_factors
    sizes = [len(v) for v in lk.group_values[:J]]
    n_slices = bt.n_slices
    r = float(np.sqrt(bt.radius2.max()))
    w = [min(s, _window(lk.group_values[g][:, 0], r)) for g, s in enumerate(sizes)]
    lines, tests = 1, 0
    for g in range(J):
        tests += 2 * lines
        lines *= w[g]
    return VisitBound(n_slices, n_slices * int(np.prod(w)), n_slices * tests, n_slices, int(np.prod(sizes)), r)

