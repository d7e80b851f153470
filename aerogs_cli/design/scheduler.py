"""Which clusters, and with which weights, at the current state (paper eqs. 19-20).

The scheduler works on the normalised schedule vector (each variable scaled to [0, 1]
by its sampled range, then multiplied by its configured weight).  Two lookups:

``centroids`` (paper)
    the ``k`` nearest schedule centroids.
``samples``
    the nearest training samples vote: the first ``k`` distinct clusters among the
    nearest samples, each at the distance of its nearest sample.  Cluster membership was
    decided by the dynamics, so a state's nearest training samples know its cluster
    better than a centroid in schedule space does.
``dynamics``
    the same vote in a key of what moves the dynamics rather than the raw schedule
    vector: the joint angles and the square roots of the payload mass and of its central
    inertias ``m (b^2 + c^2) / 12``, ``m (a^2 + c^2) / 12``, ``m (a^2 + b^2) / 12`` (the
    root spreads light payloads, where the mass-normalised dynamics change fastest).
    Velocities are left out: with box sampling the bounds cover every velocity of the
    envelope.  Each key variable is scaled to [0, 1] by its training range, then
    weighted by the configured weight of its schedule slot (``m_p, a, b, c`` for the
    mass and the three inertias).

Weights ``w_i = 1 / (D_i + eps)``, normalised to sum to 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clustering import schedule_normalise
from ..core.errors import InputError

__all__ = ["ScheduleLookup", "Neighbours", "LOOKUPS", "dynamics_key", "schedule_weights"]

#: Lookup names (the config's allowed values).
LOOKUPS = ("dynamics", "samples", "centroids")

def schedule_weights(weights, width: int) -> np.ndarray:
    """The per-variable weights of a schedule of ``width = 2 n`` variables, (2 n,).

    ``scheduler.weights`` gives one weight per variable; equal weights (the default, 12
    ones) stand for equal weights at any width.

    Raises
    ------
    InputError
        Unequal weights of another length than the schedule's.
    """
    w = np.asarray(weights, float).reshape(-1)
    if len(w) == width:
        return w
    if len(w) and np.all(w == w[0]):
        return np.full(width, w[0])
    raise InputError(f"scheduler.weights: {len(w)} weights for a schedule vector of {width} variables (n = {width // 2}): "
                     "give one per variable [joints, velocities, m_p, a, b, c], or equal weights")  # fmt: skip


def _slots(width: int) -> tuple[np.ndarray, np.ndarray]:
    """Velocity slots and the other ("static": joints and payload) slots of a schedule of
    ``width = 2 n`` variables: ``[joints (n - 4), q_dot (n), m_p, a, b, c]``."""
    m = width // 2 - 4
    vel = np.arange(m, m + m + 4)
    return vel, np.r_[np.arange(m), np.arange(width - 4, width)]


def dynamics_key(schedule: np.ndarray) -> np.ndarray:
    """Raw schedule vectors (k, 2 n) -> the ``dynamics`` key (k, 2 n).

    ``[joints, 0 x n, sqrt(m_p), sqrt(I_xx), sqrt(I_yy), sqrt(I_zz)]``, with the
    payload's central inertias about the grasp frame's axes (kg m^2) and velocities zeroed
    (for the paper, ``[eps1, eps2, 0 x 6, ...]``).
    """
    s = np.atleast_2d(np.asarray(schedule, float))
    w = s.shape[1]
    j = w // 2 - 4
    m, a, b, c = s[:, w - 4], s[:, w - 3], s[:, w - 2], s[:, w - 1]
    key = np.zeros_like(s)
    key[:, 0:j] = s[:, 0:j]
    key[:, w - 4] = np.sqrt(np.maximum(m, 0.0))
    key[:, w - 3] = np.sqrt(np.maximum(m * (b * b + c * c) / 12.0, 0.0))
    key[:, w - 2] = np.sqrt(np.maximum(m * (a * a + c * c) / 12.0, 0.0))
    key[:, w - 1] = np.sqrt(np.maximum(m * (a * a + b * b) / 12.0, 0.0))
    return key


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
    schedule_low, schedule_high : ndarray, shape (2 n,)
        Sampled ranges (``samples.h5`` attributes).
    schedule_centroids : ndarray, shape (K, 2 n)
        Normalised schedule centroids (``clusters.h5``).
    weights : sequence of 2 n floats (:func:`schedule_weights`)
    lookup : {"dynamics", "samples", "centroids"}
    k : int
    eps : float
    samples_schedule : ndarray, shape (k, 2 n), optional
        Training schedule vectors (raw units), needed by ``lookup="samples"``.
    labels : ndarray of int, shape (n,), optional
        Training labels, needed by ``lookup="samples"``.
    n_candidates : int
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
        self.w = schedule_weights(weights, np.shape(schedule_centroids)[-1])
        self.lookup = lookup
        self.eps = float(eps)
        self.n_clusters = len(schedule_centroids)
        if lookup not in LOOKUPS:
            raise InputError(f"unknown scheduler lookup {lookup!r} (one of {', '.join(LOOKUPS)})")
        if not 1 <= int(k) <= self.n_clusters:
            raise InputError(f"the scheduler cannot blend k = {k} of {self.n_clusters} clusters (1 <= k <= K)")
        self.k = int(k)
        if lookup == "dynamics":
            if samples_schedule is None:
                raise InputError("the 'dynamics' lookup needs the training schedule and labels")
            key = dynamics_key(samples_schedule)
            self.low, self.high = key.min(axis=0), key.max(axis=0)
        else:
            self.low = np.asarray(schedule_low, float)
            self.high = np.asarray(schedule_high, float)
        # the search trees are built at the first query (a compiled law never needs them)
        self._index: tuple | None = None
        if lookup == "centroids":
            self._points = np.asarray(schedule_centroids) * self.w
            self._labels = None
        else:
            if samples_schedule is None or labels is None:
                raise InputError(f"the {lookup!r} lookup needs the training schedule and labels")
            self._points = self.normalise(np.asarray(samples_schedule, float))
            self._labels = np.asarray(labels, dtype=np.int64)
            self.n_candidates = int(min(max(n_candidates, self.k), len(self._points)))

    def _built(self) -> tuple:
        """``(tree, groups)``: one k-d tree, or the per-velocity groups of (m + 4)-D trees."""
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
        """The weighted normalised centroids searched by the ``centroids`` lookup, (K, 2 n)."""
        return self._points

    def normalise(self, schedule: np.ndarray) -> np.ndarray:
        """Raw schedule vectors (k, 2 n) -> weighted normalised coordinates (k, 2 n)."""
        s = np.atleast_2d(np.asarray(schedule, float))
        if self.lookup == "dynamics":
            s = dynamics_key(s)
        return schedule_normalise(s, self.low, self.high) * self.w

    def nearest(self, schedule: np.ndarray) -> np.ndarray:
        """Top-1 cluster of each raw schedule vector, (k, 2 n) -> (k,)."""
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
        vel_slots, static_slots = _slots(z.shape[1])
        vel = np.stack([g[0] for g in self._groups])  # (G, n)
        dv2 = ((z[:, None, vel_slots] - vel[None]) ** 2).sum(axis=2)  # (rows, G)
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
            d, i = tree.query(z[:, static_slots], k=mm)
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
        """The ``k`` clusters to blend and their weights, for raw schedule vectors (k, 2 n)."""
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


MAX_VELOCITY_GROUPS = 64


def _velocity_groups(z: np.ndarray):
    """Split training samples by their (few) distinct velocity sub-vectors.

    The weighted squared distance is a velocity term, constant within a group, plus a
    term over the six other variables, so exact nearest samples come from one small
    (m + 4)-D tree per group (fast) instead of a 2n-D tree whose queries visit most nodes
    when a state's velocity is far from every training velocity.  Returns None when
    the velocities are too varied for this to pay.
    """
    from scipy.spatial import cKDTree

    vel_slots, static_slots = _slots(z.shape[1])
    vel, inverse = np.unique(z[:, vel_slots], axis=0, return_inverse=True)
    if len(vel) > MAX_VELOCITY_GROUPS:
        return None
    inverse = inverse.reshape(-1)
    groups = []
    for g, v in enumerate(vel):
        members = np.flatnonzero(inverse == g)
        groups.append((v, cKDTree(z[members][:, static_slots]), members))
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
