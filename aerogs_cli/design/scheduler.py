"""Which clusters, and with which weights, at the current state (paper eqs. 19-20).

The scheduler works on the normalised key of a lookup (each key column scaled to [0, 1]
by its range, then multiplied by the configured weight of its schedule slot).  The
lookups are plugins, one module each in :mod:`aerogs_cli.design.lookups` (``centroids``,
the paper's; ``samples`` and ``dynamics``, the nearest training samples' vote): a
lookup names its key and whether it searches the clusters' schedule centroids or the
training samples.

Weights ``w_i = 1 / (D_i + eps)``, normalised to sum to 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clustering import schedule_normalise
from .lookups import lookup_kind
from ..core.errors import InputError

__all__ = ["ScheduleLookup", "Neighbours"]


@dataclass(frozen=True)
class Neighbours:
    """Result of a lookup.

    Attributes
    ----------
    clusters : ndarray of int, shape (n, k)
        Nearest first.
    distances : ndarray, shape (n, k)
        Weighted normalised schedule distance.
    weights : ndarray, shape (n, k)
        Blending weights, each row summing to 1.
    """

    clusters: np.ndarray
    distances: np.ndarray
    weights: np.ndarray


class ScheduleLookup:
    """Nearest-cluster lookup in the weighted, normalised schedule space.

    Parameters
    ----------
    schedule_low, schedule_high : ndarray, shape (12,)
        Sampled ranges (``samples.h5`` attributes).
    schedule_centroids : ndarray, shape (K, 12)
        Normalised schedule centroids (``clusters.h5``).
    weights : sequence of 12 floats
    lookup : str
        A registered lookup (:data:`aerogs_cli.core.registry.LOOKUPS`: ``dynamics``, ``samples``, ``centroids``, ...).
    k : int
    eps : float
    samples_schedule : ndarray, shape (n, 12), optional
        Training schedule vectors (raw units), needed by a samples lookup; kept as
        :attr:`training` with the labels (the C tables are built from them).
    labels : ndarray of int, shape (n,), optional
        Training labels, needed by a samples lookup.
    n_candidates : int

    Attributes
    ----------
    kind : LookupKind
        The registered lookup.
    training : tuple (samples_schedule, labels)
        The training data given (``(None, None)`` if none).
    """

    def __init__(
        self,
        schedule_low,
        schedule_high,
        schedule_centroids,
        weights,
        *,
        lookup: str,
        k: int,
        eps: float,
        samples_schedule=None,
        labels=None,
        n_candidates: int,
    ):
        self.w = np.asarray(weights, float)
        self.kind = lookup_kind(lookup)
        self.lookup = self.kind.name
        self.eps = float(eps)
        self.n_clusters = len(schedule_centroids)
        if not 1 <= int(k) <= self.n_clusters:
            raise InputError(f"the scheduler cannot blend k = {k} of {self.n_clusters} clusters (1 <= k <= K)")
        self.k = int(k)
        self.training = (samples_schedule, labels)
        if self.kind.needs_samples and (samples_schedule is None or labels is None):
            raise InputError(f"the {lookup!r} lookup needs the training schedule and labels")
        if self.kind.own_range:
            key = self.kind.key(samples_schedule)
            self.low, self.high = key.min(axis=0), key.max(axis=0)
        else:
            self.low = np.asarray(schedule_low, float)
            self.high = np.asarray(schedule_high, float)
        # the search trees are built at the first query (a compiled law never needs them)
        self._index: tuple | None = None
        if not self.kind.needs_samples:
            self._points = np.asarray(schedule_centroids) * self.w
            self._labels = None
        else:
            self._points = self.normalise(np.asarray(samples_schedule, float))
            self._labels = np.asarray(labels, dtype=np.int64)
            self.n_candidates = int(min(max(n_candidates, self.k), len(self._points)))

    def _built(self) -> tuple:
        """``(tree, groups)``: one k-d tree, or the per-velocity groups of 6-D trees."""
        if self._index is None:
            from scipy.spatial import cKDTree

            groups = None if self._labels is None else _velocity_groups(self._points)
            self._index = (cKDTree(self._points) if groups is None else None, groups)
        return self._index

    @property
    def _tree(self):
        return self._built()[0]

    @property
    def _groups(self):
        return self._built()[1]

    @property
    def centroid_points(self) -> np.ndarray:
        """The weighted normalised centroids searched by a centroids lookup, (K, 12)."""
        return self._points

    def normalise(self, schedule: np.ndarray) -> np.ndarray:
        """Raw schedule vectors (n, 12) -> weighted normalised coordinates (n, 12)."""
        return schedule_normalise(self.kind.key(schedule), self.low, self.high) * self.w

    def nearest(self, schedule: np.ndarray) -> np.ndarray:
        """Top-1 cluster of each raw schedule vector, (n, 12) -> (n,)."""
        z = self.normalise(schedule)
        if self._labels is None:
            _, idx = self._tree.query(z, k=1)
            return np.asarray(idx, dtype=np.int64).reshape(-1)
        _, idx = self._nearest_samples(z, 1)
        return self._labels[idx[:, 0]]

    def _sample_vote(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First ``k`` distinct clusters among the nearest samples of each row.

        Starts with ``n_candidates`` samples and, for rows that found fewer than ``k``
        distinct clusters, asks for four times as many until they do.
        """
        n_samples = len(self._labels)
        m = self.n_candidates
        d_all, idx_all = self._nearest_samples(z, m)
        clusters, d, found = _first_distinct(self._labels[idx_all], d_all, self.k)
        short = np.flatnonzero(found < self.k)
        while len(short) and m < n_samples:
            m = min(4 * m, n_samples)
            d2, i2 = self._nearest_samples(z[short], m)
            c2, dd2, f2 = _first_distinct(self._labels[i2], d2, self.k)
            clusters[short], d[short], found[short] = c2, dd2, f2
            short = short[f2 < self.k]
        return clusters, d

    def _nearest_samples(self, z: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``m`` nearest training samples of each row of ``z``: (distances, indices), (n, m)."""
        n = len(z)
        if self._groups is None:
            d, idx = self._tree.query(z, k=m)
            return np.asarray(d).reshape(n, m), np.asarray(idx, dtype=np.int64).reshape(n, m)
        vel = np.stack([g[0] for g in self._groups])  # (G, 6)
        dv2 = ((z[:, None, _VEL] - vel[None]) ** 2).sum(axis=2)  # (n, G)
        order = np.argsort(dv2.min(axis=0), kind="stable")
        ds, ids = [], []
        bound = None
        # the nearest-velocity group first: its m-th distance bounds the final m-th one,
        # and a group whose velocity distance alone exceeds it for every row is skipped
        for g in order:
            if bound is not None and np.all(dv2[:, g] >= bound):
                continue
            _, tree, members = self._groups[g]
            mm = min(m, len(members))
            d, i = tree.query(z[:, _STATIC], k=mm)
            d = np.sqrt(np.asarray(d).reshape(n, mm) ** 2 + dv2[:, g : g + 1])
            ds.append(d)
            ids.append(members[np.asarray(i).reshape(n, mm)])
            if bound is None and mm == m:
                bound = d[:, -1] ** 2
        d = np.concatenate(ds, axis=1)
        idx = np.concatenate(ids, axis=1)
        top = np.argsort(d, axis=1, kind="stable")[:, :m]
        rows = np.arange(n)[:, None]
        return d[rows, top], idx[rows, top]

    def query(self, schedule: np.ndarray) -> Neighbours:
        """The ``k`` clusters to blend and their weights, for raw schedule vectors (n, 12)."""
        z = self.normalise(schedule)
        n = len(z)
        if self._labels is None:
            d, idx = self._tree.query(z, k=self.k)
            d = np.asarray(d).reshape(n, self.k)
            clusters = np.asarray(idx, dtype=np.int64).reshape(n, self.k)
        else:
            clusters, d = self._sample_vote(z)
        w = 1.0 / (d + self.eps)
        w /= w.sum(axis=1, keepdims=True)
        return Neighbours(clusters=clusters, distances=d, weights=w)


_VEL = np.arange(2, 8)
_STATIC = np.array([0, 1, 8, 9, 10, 11])
MAX_VELOCITY_GROUPS = 64


def _velocity_groups(z: np.ndarray):
    """Split training samples by their (few) distinct velocity sub-vectors.

    The weighted squared distance is a velocity term, constant within a group, plus a
    term over the six other variables, so exact nearest samples come from one small
    6-D tree per group (fast) instead of a 12-D tree whose queries visit most nodes
    when a state's velocity is far from every training velocity.  Returns None when
    the velocities are too varied for this to pay.
    """
    from scipy.spatial import cKDTree

    vel, inverse = np.unique(z[:, _VEL], axis=0, return_inverse=True)
    if len(vel) > MAX_VELOCITY_GROUPS:
        return None
    inverse = inverse.reshape(-1)
    groups = []
    for g, v in enumerate(vel):
        members = np.flatnonzero(inverse == g)
        groups.append((v, cKDTree(z[members][:, _STATIC]), members))
    return groups


def _first_distinct(lab: np.ndarray, dist: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First ``k`` distinct labels per row (rows sorted by distance).

    Returns the labels (n, k), their distances (n, k) and how many distinct labels each
    row found (n,); rows that found fewer are padded with their nearest label.
    """
    n, m = lab.shape
    # a label is "new" in a row when it does not occur earlier in that row
    earlier = (lab[:, :, None] == lab[:, None, :]) & np.tri(m, m, -1, dtype=bool)[None]
    first = ~earlier.any(axis=2)
    rank = np.cumsum(first, axis=1) - 1
    clusters = np.empty((n, k), dtype=np.int64)
    d = np.empty((n, k))
    # fill with the nearest one in case fewer than k distinct clusters were found
    clusters[:] = lab[:, :1]
    d[:] = dist[:, :1]
    rows, cols = np.nonzero(first & (rank < k))
    clusters[rows, rank[rows, cols]] = lab[rows, cols]
    d[rows, rank[rows, cols]] = dist[rows, cols]
    return clusters, d, np.minimum(first.sum(axis=1), k)
