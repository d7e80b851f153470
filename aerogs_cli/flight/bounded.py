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
        The slice factor's values group by group (ascending within a group): group s
        holds ``value_order[member_start[s]:member_start[s + 1]]``.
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
    def member_start(self) -> np.ndarray:
        """Where each group's values start in :attr:`value_order` (n_slices + 1,), int32."""
        counts = np.bincount(self.slice_of_value, minlength=self.n_slices)
        return np.r_[0, np.cumsum(counts)].astype(np.int32)

    def slice_values(self, lk: LookupTables) -> np.ndarray:
        """The slice factor's values in :attr:`value_order`, (values, dims)."""
        if self.slice_factor < 0:
            return np.zeros((1, 1))
        return lk.group_values[self.slice_factor][self.value_order]

    def slice_box(self, lk: LookupTables) -> np.ndarray:
        """Per group, the smallest then the largest of each column over its values,
        (n_slices, 2 dims): the box whose distance to the key bounds the group's term."""
        if self.slice_factor < 0:
            return np.zeros((1, 2))
        v, start = self.slice_values(lk), self.member_start
        lo = np.minimum.reduceat(v, start[:-1], axis=0)
        hi = np.maximum.reduceat(v, start[:-1], axis=0)
        return np.hstack([lo, hi])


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
    order = np.argsort(of_value, kind="stable").astype(np.int32)  # group by group
    return BoundedTables(J, sf, r2, box_lo, box_hi, of_value, jstride.astype(np.int32), labels, lk.label_bits, order)


@dataclass(frozen=True)
class VisitBound:
    """Counts that bound one bounded lookup, per path, by construction (no sampling).

    Three paths, by where the joint key is: ``inside`` the joint grid's box, within the
    list's ``margin`` (:data:`OUT_MARGIN`) outside it, ``beyond`` that.  The payload key
    may be anywhere: the radii hold over the joint box whatever the payload.

    Attributes
    ----------
    slices : int
        Slices scanned, at most (all slice groups: the cap test is not counted on).
    samples, samples_margin, samples_beyond : int
        Samples visited, at most, on each path: ``slices`` x the most joint grid points
        strictly within ``r`` of any joint key (a disk, not a box), ``r`` the largest
        radius inside, the radius plus the margin (the cap of a key outside the box by
        ``delta`` is below ``(R + delta)^2``) within it; beyond it every sample.
    tests, tests_margin : int
        Failed pruning tests, at most (two-joint scan: one per slice for the rows, one
        per row entered; the general scan: two per grid line entered, per level).
    values, values_beyond : int
        Payload values whose term is computed in one lookup, at most: every group's term
        is made exact at most once per slice key (on top, a box bound per group when
        the slice key changes).
    n_slices, n_joint : int
    radius : float
        Largest ``R_p`` (weighted normalised key units).
    """

    slices: int
    samples: int
    tests: int
    n_slices: int
    n_joint: int
    radius: float
    samples_margin: int = 0
    tests_margin: int = 0
    samples_beyond: int = 0
    values: int = 0
    values_beyond: int = 0


def _window(values: np.ndarray, r: float) -> int:
    """Most sorted values inside any closed interval of length 2 r."""
    v = np.sort(values)
    if not np.isfinite(r):
        return len(v)
    hi = np.searchsorted(v, v + 2.0 * r, side="right")
    return int((hi - np.arange(len(v))).max())


def _disk(v0: np.ndarray, v1: np.ndarray, r: float, sub: int = 16) -> tuple[int, int]:
    """(points, rows): the most grid points ``(v0_i, v1_j)`` within ``r`` (closed) of any
    point of the plane, and the most rows ``v0_i`` within ``r`` of any abscissa.

    An upper bound by construction: the abscissa line is cut at every ``v0_i`` and
    ``v0_i +- r`` and each piece into ``sub`` intervals; on an interval each row counts
    as near as the interval's nearest point to it, and a row at distance ``t`` holds at
    most the window of ``v1`` of half-width ``sqrt(r^2 - t^2)``, wherever the ordinate.
    """
    v0, v1 = np.sort(v0), np.sort(v1)
    if not np.isfinite(r):
        return len(v0) * len(v1), len(v0)
    cuts = np.unique(np.concatenate([v0, v0 - r, v0 + r]))
    edges = np.unique(np.concatenate([np.linspace(a, b, sub + 1) for a, b in zip(cuts[:-1], cuts[1:])]))
    lo, hi = edges[:-1, None], edges[1:, None]
    t = np.maximum(0.0, np.maximum(lo - v0[None, :], v0[None, :] - hi))  # (intervals, rows)
    near = t <= r
    half = np.sqrt(np.maximum(0.0, r * r - t * t))
    ends = np.searchsorted(v1, v1[None, None, :] + 2.0 * half[..., None], side="right")
    per_row = (ends - np.arange(len(v1))).max(axis=2)  # (intervals, rows)
    points = int(np.where(near, per_row, 0).sum(axis=1).max())
    return points, int(near.sum(axis=1).max())


def visit_bound(lk: LookupTables, bt: BoundedTables) -> VisitBound:
    """Counts that bound one lookup on each path (see :class:`VisitBound`)."""
    J = bt.n_joint_factors
    vals = [lk.group_values[g][:, 0] for g in range(J)]
    sizes = [len(v) for v in vals]
    n_slices, n_joint = bt.n_slices, int(np.prod(sizes))
    r = float(np.sqrt(bt.radius2.max()))
    n_values = len(bt.slice_of_value)

    def counts(radius: float) -> tuple[int, int]:
        radius *= 1.0 + 10 * SLACK  # the float rounding of the sums and of the cap
        if J == 2:  # ag_scan_slice2: one failed row test per slice, one failed point test per row
            points, rows = _disk(vals[0], vals[1], radius)
            return min(points, n_joint), 1 + rows
        w = [min(sz, _window(v, radius)) for v, sz in zip(vals, sizes)]
        lines, tests = 1, 0
        for g in range(J):
            tests += 2 * lines
            lines *= w[g]
        return int(np.prod(w)), tests

    inside, t_in = counts(r)
    margin, t_margin = counts(r + OUT_MARGIN * (1.0 + 1e-3))
    return VisitBound(n_slices, n_slices * inside, n_slices * t_in, n_slices, n_joint, r,
                      n_slices * margin, n_slices * t_margin, n_slices * n_joint, n_values, n_values)


def _disk_table(lk: LookupTables, J: int, radius: float, n: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """(radii, points): the disk count at ``n + 1`` radii from 0 to ``radius`` (each entry
    bounds every radius up to it: look a radius up with ``searchsorted(radii, r)``)."""
    vals = [lk.group_values[g][:, 0] for g in range(J)]
    radii = np.linspace(0.0, radius, n + 1)
    if J == 2:
        pts = [_disk(vals[0], vals[1], r)[0] for r in radii]
    else:
        pts = [int(np.prod([min(len(v), _window(v, r)) for v in vals])) for r in radii]
    return radii, np.array(pts, np.int64)


def payload_visit_bound(lk: LookupTables, bt: BoundedTables, *, evaluations: int = 200_000, batch: int = 2048,
                        min_width: float = 1e-3) -> tuple[int, int]:
    """Samples visited by one lookup, at most, for joints inside the box and a payload key
    inside the training payloads' box, by branch and bound over boxes of the payload key.

    On a box P of payload keys every slice's term lies in ``[L_s, U_s]`` (the smallest
    over its values of the least and of the largest squared distance from P), so the
    nearest slice's term is at most ``M = min U_s`` and the cap at most ``M + R^2`` (R the
    largest radius of a slice that can be the nearest, ``L_s <= M``); a slice is scanned
    only if ``L_s`` is below that, and visits at most the disk count of radius
    ``sqrt(min(M + R^2 - L_s, R^2))``.  The box with the largest sum is split in two along
    its longest side until every box's sum is at most the best found at a box's centre
    (then the bound is tight), its width is below ``min_width``, or ``evaluations`` boxes
    are done.  Returns (bound, the largest sum at a box centre: a value attained by a key
    of the box, not a bound).

    A bound on counts (inside both boxes); the radii and terms carry a relative slack of
    ``10 SLACK`` for the float rounding of the C sums.
    """
    J, sf = bt.n_joint_factors, bt.slice_factor
    if sf < 0:
        every = visit_bound(lk, bt).samples
        return every, every
    vals = bt.slice_values(lk)  # group by group
    start = bt.member_start[:-1]
    r2 = np.minimum(bt.radius2, _HUGE)
    radii, pts = _disk_table(lk, J, float(np.sqrt(r2.max())) * (1.0 + 10 * SLACK))
    slack = 1.0 + 10 * SLACK

    def sums(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(boxes,) bound of the visits per box of payload keys (lo, hi: (boxes, dims))."""
        gap = np.maximum(0.0, np.maximum(lo[:, None, :] - vals[None], vals[None] - hi[:, None, :]))
        far = np.maximum(np.abs(vals[None] - lo[:, None, :]), np.abs(vals[None] - hi[:, None, :]))
        dmin, dmax = (gap**2).sum(axis=2), (far**2).sum(axis=2)  # (boxes, values)
        L = np.minimum.reduceat(dmin, start, axis=1) / slack  # (boxes, slices)
        U = np.minimum.reduceat(dmax, start, axis=1) * slack
        M = U.min(axis=1, keepdims=True)
        Rb = np.where(L <= M, r2[None], 0.0).max(axis=1, keepdims=True) * slack
        rad2 = np.minimum(M + Rb - L, Rb)
        idx = np.searchsorted(radii, np.sqrt(np.maximum(rad2, 0.0)))
        per = np.where(rad2 > 0, pts[np.minimum(idx, len(radii) - 1)], 0)
        per = np.where(idx >= len(radii), n_joint, per)
        return per.sum(axis=1)

    n_joint = int(np.prod([len(lk.group_values[g]) for g in range(J)]))
    dims = np.flatnonzero(lk.key_group == sf)
    box_lo, box_hi = bt.key_box_low[dims], bt.key_box_high[dims]
    # start: a grid of 4 per dimension
    edges = [np.linspace(a, b, 5) for a, b in zip(box_lo, box_hi)]
    grid = np.array(np.meshgrid(*[np.arange(4)] * len(dims), indexing="ij")).reshape(len(dims), -1).T
    lo = np.stack([edges[c][grid[:, c]] for c in range(len(dims))], axis=1)
    hi = np.stack([edges[c][grid[:, c] + 1] for c in range(len(dims))], axis=1)
    bound = sums(lo, hi)
    seen = int(sums(0.5 * (lo + hi), 0.5 * (lo + hi)).max())
    done = len(lo)
    while done < evaluations:
        order = np.argsort(-bound)
        top = order[:batch]
        top = top[(bound[top] > seen) & ((hi[top] - lo[top]).max(axis=1) > min_width)]
        if len(top) == 0:
            break
        keep = np.setdiff1d(np.arange(len(lo)), top)
        a_lo, a_hi = lo[top].copy(), hi[top].copy()
        axis = np.argmax(a_hi - a_lo, axis=1)
        rows = np.arange(len(top))
        mid = 0.5 * (a_lo[rows, axis] + a_hi[rows, axis])
        b_lo, b_hi = a_lo.copy(), a_hi.copy()
        a_hi[rows, axis], b_lo[rows, axis] = mid, mid
        n_lo, n_hi = np.vstack([a_lo, b_lo]), np.vstack([a_hi, b_hi])
        n_bound = sums(n_lo, n_hi)
        c = 0.5 * (n_lo + n_hi)
        seen = max(seen, int(sums(c, c).max()))
        lo, hi = np.vstack([lo[keep], n_lo]), np.vstack([hi[keep], n_hi])
        bound = np.concatenate([bound[keep], n_bound])
        done += len(n_lo)
    return int(bound.max()), seen
