"""Calibrated bounds: split-conformal inflation of each cluster's bounds on held-out states.

The training bounds (percentiles over a cluster's grid members) say nothing about the
states *between* grid points that the scheduler assigns to the cluster in flight.
Calibration measures exactly that premise.  States are drawn from the envelope's
distribution (:func:`aerogs_cli.design.sampling.envelope_states`, their own seed, disjoint from
training and from validate's test set), assigned to a cluster by the scheduler's own
lookup (top-1), and scored against that cluster's training bounds:

    s_m = ||Delta_m|| / gamma_m_train,      s_a = ||Delta_a|| / gamma_a_train.

For one block and one cluster with n calibration scores, the r-th smallest score
``s_(r)`` covers a fresh exchangeable state of that cluster with probability
``U_(r) ~ Beta(r, n + 1 - r)`` (the coverage of an order statistic of continuous scores).
The calibrated rank is the smallest r with ``P(U_(r) < 1 - alpha') <= delta'``, so that,
with confidence ``1 - delta'`` over the calibration draw, the inflated bound
``max(1, s_(r)) * gamma_train`` covers at least ``1 - alpha'`` of the cluster's states.
Both blocks use ``alpha' = alpha / 2`` and ``delta' = delta / 2``; by the union bound,
with confidence ``1 - delta``, at least ``1 - alpha`` of the states the scheduler assigns
to the cluster lie inside *both* calibrated bounds.  A cluster needs
``n >= log(delta') / log(1 - alpha')`` scores (736 for alpha = 0.01, delta = 0.05), so
states are drawn in batches until every cluster holds that many, or a cap is reached
(clusters below it are reported as under-calibrated and get their largest score).

The inflation never shrinks a bound (``max(1, .)``): with box sampling the training
additive bound holds over the whole velocity box by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = [
    "min_calibration_size",
    "pac_rank",
    "BlockCalibration",
    "calibrate_block",
    "Calibration",
    "calibrate",
]


def min_calibration_size(alpha: float, delta: float) -> int:
    """Fewest scores for which any rank meets ``(alpha, delta)``: the largest score then does."""
    return int(math.ceil(math.log(delta) / math.log1p(-alpha)))


def pac_rank(n: int, alpha: float, delta: float) -> int:
    """Smallest 1-based rank r with ``BetaCDF(1 - alpha; r, n + 1 - r) <= delta``; 0 if none.

    Parameters
    ----------
    n : int
        Number of calibration scores.
    alpha, delta : float
        Miscoverage and confidence levels.
    """
    if n < 1:
        return 0
    from scipy.stats import beta as beta_dist  # here: scipy.stats takes a second to import

    r = np.arange(1, n + 1)
    ok = beta_dist.cdf(1.0 - alpha, r, n + 1 - r) <= delta
    return int(np.argmax(ok)) + 1 if ok.any() else 0


@dataclass(frozen=True)
class BlockCalibration:
    """Calibration of one block (multiplicative or additive) for K clusters.

    Attributes
    ----------
    factor : ndarray, shape (K,)
        ``max(1, s_(r))``; the largest score for an under-calibrated cluster (1 if none).
    count : ndarray of int, shape (K,)
        Calibration scores per cluster.
    rank : ndarray of int, shape (K,)
        The rank used (0: under-calibrated).
    """

    factor: np.ndarray
    count: np.ndarray
    rank: np.ndarray


def calibrate_block(scores: np.ndarray, clusters: np.ndarray, k: int, alpha: float, delta: float) -> BlockCalibration:
    """Per-cluster calibrated inflation factor of one block (module docstring).

    Parameters
    ----------
    scores : ndarray, shape (n,)
        Score of each calibration state against its cluster's training bound.
    clusters : ndarray of int, shape (n,)
    k : int
    alpha, delta : float
        The block's levels.
    """
    scores = np.asarray(scores, float)
    clusters = np.asarray(clusters, dtype=np.int64)
    order = np.lexsort((scores, clusters))
    s = scores[order]
    count = np.bincount(clusters, minlength=k)
    start = np.r_[0, np.cumsum(count)[:-1]]
    ranks = {int(n): pac_rank(int(n), alpha, delta) for n in np.unique(count)}
    rank = np.array([ranks[int(n)] for n in count], dtype=np.int64)
    factor = np.ones(k)
    for j in range(k):
        n = count[j]
        if n == 0:
            continue
        pick = s[start[j] + rank[j] - 1] if rank[j] > 0 else s[start[j] + n - 1]
        factor[j] = max(1.0, float(pick))
    return BlockCalibration(factor=factor, count=count, rank=rank)


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    m, a : BlockCalibration
        The multiplicative and additive blocks.
    n_states : int
        Calibration states drawn in all.
    n_required : int
        Scores a cluster needs for the guarantee.
    alpha, delta : float
        Overall levels (each block uses half of each).
    """

    m: BlockCalibration
    a: BlockCalibration
    n_states: int
    n_required: int
    alpha: float
    delta: float

    @property
    def under_calibrated(self) -> np.ndarray:
        """Clusters with fewer scores than the guarantee needs, (u,) int."""
        return np.flatnonzero(self.m.count < self.n_required)


def calibrate(
    score_batch: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]],
    k: int,
    *,
    alpha: float,
    delta: float,
    batch: int,
    max_states: int,
    progress: Callable[[str, int, int], None] | None = None,
    executor=None,
    shared: dict | None = None,
    n_jobs: int | None = None,
) -> Calibration:
    """Draw calibration batches until every cluster has enough scores, then calibrate.

    Parameters
    ----------
    score_batch : callable
        ``score_batch(i, **shared) -> (clusters, s_m, s_a)`` for batch ``i`` (its states
        seeded by ``i``, so the result depends only on how many batches are drawn).
    k : int
        Number of clusters.
    alpha, delta : float
        Overall levels.
    batch, max_states : int
        States per batch; stop after this many states at most.
    executor : Executor, optional
        Scores as many batches at once as it has workers (``score_batch`` must then be a
        module-level function).  Batches past the one that completes every cluster are
        dropped, so the result is the sequential one whatever the workers.
    shared : dict, optional
        Keyword arguments of every ``score_batch`` call (the map's shared data).
    n_jobs : int, optional
        The stage's own worker count (see :meth:`Executor.imap`).
    """
    need = min_calibration_size(alpha / 2.0, delta / 2.0)
    n_batches = max(1, -(-max_states // batch))
    shared = dict(shared or {})
    width = 1 if executor is None else max(1, executor.workers(n_jobs))
    cl, sm, sa = [], [], []
    count = np.zeros(k, dtype=np.int64)
    # every cluster needs `need` scores, so at least this many batches are drawn: the
    # first round scores that many at once (no more, so K = 1 draws one batch)
    first = max(1, min(n_batches, -(-need * k // batch)))
    i = 0
    while i < n_batches:
        ids = list(range(i, min(n_batches, i + (min(width, first) if i == 0 else width))))
        if executor is None or len(ids) == 1:
            results = [score_batch(j, **shared) for j in ids]
        else:
            results = executor.map(score_batch, ids, shared=shared, n_jobs=n_jobs, task="bound: calibration batches")
        i = ids[-1] + 1
        complete = False
        for c, m_, a_ in results:  # in batch order: stop at the batch the sequential loop stops at
            cl.append(c)
            sm.append(m_)
            sa.append(a_)
            count += np.bincount(c, minlength=k)
            if progress is not None:
                progress("bound: calibration", int(min(count.min(), need)), need)
            if count.min() >= need:
                complete = True
                break
        if complete:
            break
    clusters = np.concatenate(cl)
    bm = calibrate_block(np.concatenate(sm), clusters, k, alpha / 2.0, delta / 2.0)
    ba = calibrate_block(np.concatenate(sa), clusters, k, alpha / 2.0, delta / 2.0)
    return Calibration(m=bm, a=ba, n_states=len(clusters), n_required=need, alpha=alpha, delta=delta)
