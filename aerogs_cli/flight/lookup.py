"""The scheduler lookup as tables for the C law (every lookup specific lives here).

The C lookup is data driven.  A *key* is computed from the schedule vector
``s = [eps1, eps2, q_dot (6), m_p, a, b, c]`` extended by the payload's central inertia
``[m (b^2+c^2)/12, m (a^2+c^2)/12, m (a^2+b^2)/12]`` (sources 12-14): key dimension j is
``(f[source_j] - low_j) / span_j * weight_j``, the same arithmetic as
:meth:`ScheduleLookup.normalise`; sources 15-18 are the square roots of the payload
mass and central inertias (the ``dynamics`` key).  Dimensions that are always zero
(weight zero, or velocity slots of the ``dynamics`` key) are dropped: they add exact
zeros to every distance.

``centroids``
    brute force over the K weighted centroids, k nearest: exact, K n_key operations.
``samples``, ``dynamics`` (the nearest-sample vote in the schedule or the dynamics key)
    the training keys must form a product of a few factors (each joint angle, the
    velocity vectors, the payloads; the grid need not be regular and may have holes).
    A squared distance is then a sum of one term per factor, and the C code enumerates
    samples in increasing distance best-first over the factors' sorted values until it
    has met ``k`` distinct clusters -- the same answer as a search over every sample.
    Its memory is bounded by the factors' sizes plus a fixed frontier; a lookup that
    would outgrow the frontier scans every sample instead (still exact; counted).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

__all__ = ["LookupTables", "lookup_tables", "pack_labels", "FACTOR_OF_SOURCE", "N_SOURCES"]

#: Sources of the key: 12 schedule variables, the payload's central inertia (12-14), the
#: square roots of the payload mass and of those inertias (15-18).
N_SOURCES = 19
#: Product-grid factor of each key source of the paper (n = 6): eps1, eps2, velocities, payload.
FACTOR_OF_SOURCE = (0, 1, 2, 2, 2, 2, 2, 2) + (3,) * 11


def factor_of_source(source: int, width: int, *, joint_block: bool = False) -> int:
    """Product-grid factor of a key source of a ``width = 2 n`` schedule: each joint its
    own factor (``joint_block``: the joints one factor), then the velocities, then the
    payload (its variables, central inertias and square roots)."""
    m = width // 2 - 4
    if source < m:
        return 0 if joint_block else source
    first = 1 if joint_block else m
    return first if source < width - 4 else first + 1
#: Most clusters a C table indexes (labels are 16-bit at most, the all-ones value meaning none).
MAX_CLUSTERS = 32767

#: Largest product table accepted, as a multiple of the number of samples (holes).
MAX_FILL = 16


@dataclass(frozen=True)
class LookupTables:
    """Tables of one lookup.

    Attributes
    ----------
    mode : str
        The Python lookup's name (a registered lookup, :mod:`aerogs_cli.design.lookups`).
    searches : {"centroids", "samples"}
        What the C code searches: the weighted centroids, or the samples' vote.
    k : int
        Clusters blended.
    eps : float
    n_clusters : int
    key_source : ndarray of int, shape (d,)
    key_low, key_span, key_weight : ndarray, shape (d,)
    centroids : ndarray, shape (K, d)
        Weighted centroid keys (centroids mode; zeros otherwise).
    group_values : list of ndarray, shape (n_g, d_g)
        The factors' distinct key values (samples mode).
    key_group, key_column : ndarray of int, shape (d,)
        Factor of each key dimension and its column in that factor.
    labels : ndarray of int16, shape (prod n_g,)
        Cluster of the sample at each product index (-1: none).  The C tables hold them
        packed (:attr:`label_bits`, :meth:`packed_labels`).
    n_samples : int
    """

    mode: str
    searches: str
    k: int
    eps: float
    n_clusters: int
    key_source: np.ndarray
    key_low: np.ndarray
    key_span: np.ndarray
    key_weight: np.ndarray
    centroids: np.ndarray
    group_values: list
    key_group: np.ndarray
    key_column: np.ndarray
    labels: np.ndarray
    n_samples: int

    @property
    def over_centroids(self) -> bool:
        """The C code searches the weighted centroids (not the samples)."""
        return self.searches == "centroids"

    @property
    def group_size(self) -> np.ndarray:
        return np.array([len(v) for v in self.group_values], dtype=np.int32)

    @property
    def label_bits(self) -> int:
        """Bits per packed label: enough for the clusters and the all-ones "no sample"."""
        return max(1, int(self.n_clusters).bit_length())

    def packed_labels(self) -> np.ndarray:
        """The labels as :attr:`label_bits`-bit fields, little-endian, label i at bit
        ``i * label_bits`` (all ones: no sample), plus two zero bytes so that a reader may
        always load three bytes; uint8, shape (ceil(n * bits / 8) + 2,)."""
        return pack_labels(self.labels, self.label_bits)

    @property
    def joint_factors(self) -> int:
        """Leading factors that are one key column each (sorted values): the joint angles
        the bounded lookup walks outward (0 for a centroids lookup)."""
        if self.over_centroids:
            return 0
        n = 0
        for g, v in enumerate(self.group_values):
            if v.shape[1] != 1 or int(np.sum(self.key_group == g)) != 1:
                break
            n += 1
        return n

    @property
    def bounded_supported(self) -> bool:
        """The bounded lookup applies: at least one joint factor and at most one other
        factor with more than one value (``lookup_bounded.inc``)."""
        J = self.joint_factors
        return J >= 1 and sum(len(v) > 1 for v in self.group_values[J:]) <= 1

    @property
    def group_stride(self) -> np.ndarray:
        size = self.group_size
        stride = np.ones(len(size), dtype=np.int64)
        for g in range(len(size) - 2, -1, -1):
            stride[g] = stride[g + 1] * size[g + 1]
        return stride.astype(np.int32)


def pack_labels(labels: np.ndarray, bits: int) -> np.ndarray:
    """Labels as ``bits``-bit fields, little-endian, label i at bit ``i * bits`` (all ones:
    no sample), plus two zero bytes; uint8."""
    none = (1 << bits) - 1
    v = np.where(labels < 0, none, labels).astype(np.uint32)
    b = ((v[:, None] >> np.arange(bits, dtype=np.uint32)) & 1).astype(np.uint8).ravel()
    return np.concatenate([np.packbits(b, bitorder="little"), np.zeros(2, np.uint8)])


def _key_transform(lookup) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(slot, source, low, span, weight) of the key dimensions that can be non-zero.

    As :meth:`ScheduleLookup.normalise`: slot j of the weighted key is
    ``(f_j(s) - low_j) / span_j * w_j`` with ``f_j`` the C key source the lookup names
    for slot j (:attr:`~aerogs_cli.design.lookups.LookupKind.c_sources`; None: zero there).
    """
    low, high, w = (np.asarray(x, float) for x in (lookup.low, lookup.high, lookup.w))
    span = np.where(high - low > 0, high - low, 1.0)
    sources = lookup.kind.sources(len(w))
    keep = np.array([j for j in range(len(w)) if w[j] > 0 and sources[j] is not None], dtype=np.int64)
    source = np.array([sources[j] for j in keep], dtype=np.int32)
    return keep, source, low[keep], span[keep], w[keep]


def lookup_tables(lookup, *, samples_schedule=None, labels=None) -> LookupTables:
    """Tables of a :class:`~aerogs_cli.design.scheduler.ScheduleLookup`.

    Parameters
    ----------
    lookup : ScheduleLookup
    samples_schedule : ndarray, shape (n, 12), optional
        Training schedule vectors (raw units), for the samples lookup.
    labels : ndarray of int, shape (n,), optional
        Their clusters.

    Raises
    ------
    InputError
        The training keys do not form a product grid (or repeat a key), or a size
        exceeds what the C tables index.
    """
    slots, source, low, span, weight = _key_transform(lookup)
    d = len(source)
    K = int(lookup.n_clusters)
    if K > MAX_CLUSTERS:
        raise InputError(f"the C law indexes at most {MAX_CLUSTERS} clusters (this design has {K})")
    if K > 32767:
        raise InputError(f"{K} clusters: the C tables index at most 32767")
    empty = [np.zeros((0, 1))]
    common = dict(searches=lookup.kind.searches, k=int(lookup.k), eps=float(lookup.eps), n_clusters=K, key_source=source, key_low=low,
                  key_span=span, key_weight=weight)  # fmt: skip
    if not lookup.kind.needs_samples:
        # the tree holds the weighted centroids exactly as the Python lookup compares them
        cent = np.asarray(lookup.centroid_points, float)[:, slots]
        return LookupTables(mode=lookup.lookup, centroids=cent, group_values=empty,
                            key_group=np.zeros(d, np.int32), key_column=np.zeros(d, np.int32),
                            labels=np.full(1, -1, np.int16), n_samples=0, **common)  # fmt: skip
    if samples_schedule is None or labels is None:
        raise InputError("the samples lookup needs the training schedule and labels")
    z = lookup.normalise(np.asarray(samples_schedule, float))[:, slots]
    lab = np.asarray(labels, dtype=np.int64)
    width = len(np.asarray(lookup.w))
    try:
        return _sample_tables(lookup, z, lab, [factor_of_source(s, width) for s in source], common)
    except _NotAProduct as exc:
        if np.sum(source < width // 2 - 4) < 2:  # one joint in the key at most: no other product to try
            raise InputError(str(exc)) from None
        try:  # a space-filling joint design: the joints as one factor (the tree lookup)
            return _sample_tables(lookup, z, lab, [factor_of_source(s, width, joint_block=True) for s in source], common)
        except _NotAProduct as exc2:
            raise InputError(str(exc2)) from None


class _NotAProduct(Exception):
    pass


def _sample_tables(lookup, z, lab, factor_of_dim, common) -> LookupTables:
    """The product-grid tables of the keys ``z`` with the factor of each key dimension."""
    d, K = z.shape[1], common["n_clusters"]
    factor = np.asarray(factor_of_dim)
    groups = sorted(set(factor.tolist()))
    key_group = np.empty(d, np.int32)
    key_column = np.empty(d, np.int32)
    values, inverse = [], []
    for gi, g in enumerate(groups):
        dims = np.flatnonzero(factor == g)
        key_group[dims] = gi
        key_column[dims] = np.arange(len(dims))
        v, inv = np.unique(z[:, dims], axis=0, return_inverse=True)
        if len(v) >= 65535:
            raise InputError(f"factor {gi} of the sample grid has {len(v)} values (the C lookup indexes 65535)")
        values.append(v)
        inverse.append(inv.reshape(-1))
    sizes = [len(v) for v in values]
    total = int(np.prod(sizes))
    n = len(z)
    if total > MAX_FILL * n:
        raise _NotAProduct(f"the training samples are not a product grid ({n} samples, product of factors "
                           f"{' x '.join(map(str, sizes))} = {total}); the C samples lookup needs one")  # fmt: skip
    flat = np.zeros(n, dtype=np.int64)
    for inv, size in zip(inverse, sizes):
        flat = flat * size + inv
    if len(np.unique(flat)) != n:
        raise InputError("two training samples share one lookup key: the nearest-sample vote is ambiguous")
    table = np.full(total, -1, dtype=np.int16)
    table[flat] = lab
    return LookupTables(mode=lookup.lookup, centroids=np.zeros((K, d)), group_values=values, key_group=key_group,
                        key_column=key_column, labels=table, n_samples=n, **common)  # fmt: skip
