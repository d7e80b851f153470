"""Tables of the k-d tree lookup (``c/lookup_tree.inc``): the samples vote when the joints
are a space-filling design, not a product grid.

The training keys are then a product of a *joint block* (the m >= 2 joint columns of the
key as one factor: the design's joint points, :mod:`.lookup`) and the other factors (the
payloads; the velocities, one value in a space-filling design).  At most one of those
has several values: its values are the *slices*.  The squared distance of a key to a
sample is, as the best-first lookup sums it, the joint part ``dJ = t_1^2 + ... + t_m^2``
(key order) plus each other factor's term in factor order.

Offline, :func:`tree_tables` builds a k-d tree over the joint points: a node of more than
:data:`LEAF_SIZE` points is split at the median of its widest coordinate; every node
keeps the bounding box of its points, and the points are stored leaf by leaf.  Online:

1. the terms of the other factors (kept while the payload's key is unchanged) and the
   slices in increasing term order;
2. depth first from the root, the nearer child first (an explicit stack of at most the
   tree's depth + 1 nodes, in the state's working memory); a node is skipped when its
   box bound, summed with the smallest slice term as a sample's distance is, reaches the
   current k-th distance;
3. in a leaf, every point's ``dJ``, then its slices in increasing term order until a
   distance reaches the k-th; each sample's label votes in a sorted list of the k best
   distinct clusters (each at its nearest sample's distance).

**Exact in floating point, without slack.** A box bound sums, per key column in key
order, the square of the key's gap to the box (0 inside), and the gap is never larger
than the rounded ``|key - point|`` of any point in the box (rounding is monotone, and a
table's values and box limits round alike), so the rounded bound never exceeds a rounded
``dJ``, and a rounded sum with the slice terms is monotone in each term: a skipped sample
is at or beyond the k-th distance.  No allocation, no fallback: the worst case, by
construction, is every node once and every sample once (:func:`visit_bound`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .lookup import LookupTables

__all__ = ["TreeTables", "tree_supported", "tree_tables", "TreeBound", "visit_bound", "LEAF_SIZE"]

#: Most joint points per leaf.
LEAF_SIZE = 8


@dataclass(frozen=True)
class TreeTables:
    """Constants of the k-d tree lookup.

    Attributes
    ----------
    lookup : LookupTables
        The lookup with the joint block's points (factor 0) in leaf order and its labels
        permuted with them (the best-first lookup over it answers the same).
    node : ndarray of int32, shape (N, 2)
        Per node ``(first, count)``: a leaf holds the points ``first .. first + count - 1``;
        an inner node has ``count = 0`` and the children ``first`` and ``first + 1``.
        Node 0 is the root.
    box : ndarray, shape (N, 2 m)
        Per node the smallest and largest value of each joint key column over its points.
    slice_factor : int
        The factor whose values are the slices (-1: one slice).
    slice_labels : ndarray of int16, shape (P x S,)
        The label of joint point p (leaf order) in slice s at ``p S + s`` (-1: none).
    depth : int
        Nodes on the longest root-to-leaf path (the search's stack holds at most depth + 1).
    """

    lookup: LookupTables
    node: np.ndarray
    box: np.ndarray
    slice_factor: int
    slice_labels: np.ndarray
    depth: int

    @property
    def n_nodes(self) -> int:
        return len(self.node)

    @property
    def n_slices(self) -> int:
        return 1 if self.slice_factor < 0 else len(self.lookup.group_values[self.slice_factor])


def tree_supported(lk: LookupTables) -> bool:
    """The tree lookup applies: a samples lookup whose first factor holds two or more key
    columns (the joint block, columns in key order) and at most one other factor with
    several values."""
    if lk.over_centroids or not len(lk.group_values):
        return False
    dims = int(np.sum(lk.key_group == 0))
    if dims < 2 or lk.group_values[0].shape[1] != dims:
        return False
    cols = lk.key_column[lk.key_group == 0]
    return bool(np.all(cols == np.arange(dims))) and sum(len(v) > 1 for v in lk.group_values[1:]) <= 1


def tree_tables(lk: LookupTables, leaf_size: int = LEAF_SIZE) -> TreeTables:
    """The k-d tree and the leaf-order labels of a samples lookup (:func:`tree_supported`)."""
    if not tree_supported(lk):
        raise ValueError("the tree lookup needs the joints as the first factor and at most one other multi-valued factor")
    if leaf_size < 1:
        raise ValueError(f"leaf_size must be >= 1, got {leaf_size}")
    points = np.asarray(lk.group_values[0], float)
    P, m = points.shape
    nodes = [[np.arange(P), 1]]  # (points, depth); children are appended in pairs
    node = []
    perm: list[np.ndarray] = []
    depth = 1
    i = 0
    while i < len(nodes):  # breadth first: the children of node i are the next free pair
        idx, level = nodes[i]
        depth = max(depth, level)
        if len(idx) <= leaf_size:
            node.append((sum(len(p) for p in perm), len(idx)))
            perm.append(idx)
        else:
            p = points[idx]
            axis = int(np.argmax(p.max(axis=0) - p.min(axis=0)))
            order = idx[np.argsort(p[:, axis], kind="stable")]
            half = len(order) // 2
            node.append((len(nodes), 0))
            nodes += [[order[:half], level + 1], [order[half:], level + 1]]
        i += 1
    box = np.stack([np.r_[points[idx].min(axis=0), points[idx].max(axis=0)] for idx, _ in nodes])
    order = np.concatenate(perm)
    labels = np.asarray(lk.labels).reshape(P, -1)[order].reshape(-1).astype(np.int16)
    values = [points[order]] + list(lk.group_values[1:])
    permuted = dataclasses.replace(lk, group_values=values, labels=labels)
    many = [g for g in range(1, len(values)) if len(values[g]) > 1]
    return TreeTables(permuted, np.array(node, np.int32), box, many[0] if many else -1, labels, depth)


@dataclass(frozen=True)
class TreeBound:
    """Worst case of one tree lookup, by construction (any key).

    Attributes
    ----------
    samples : int
        Sample distances formed, at most: every sample once (joint points x slices).
    points : int
        Joint parts ``dJ`` computed, at most (every joint point).
    nodes : int
        Box bounds computed, at most (every node once).
    stack : int
        Nodes on the search's stack, at most (depth + 1).
    """

    samples: int
    points: int
    nodes: int
    stack: int


def visit_bound(tt: TreeTables) -> TreeBound:
    """The counts that bound one lookup (see :class:`TreeBound`)."""
    P = len(tt.lookup.group_values[0])
    return TreeBound(P * tt.n_slices, P, tt.n_nodes, tt.depth + 1)
