"""Operating-point clustering: feature maps, K-Means, the elbow rule.

Two feature maps turn a sample's dynamics into a vector whose Euclidean distance
K-Means minimises:

``paper``
    ``[vech(M) (n (n + 1) / 2: 21 for n = 6), N (n)]`` as in the paper.
``inertia``
    ``[vech(logm M), w_N * N_v]``.  The matrix logarithm (through ``eigh``)
    makes distance measure *relative* inertia change: M spans a condition number of
    thousands here (a light link next to a 6 kg body), and raw ``vech(M)`` distances are
    dominated by the large entries while the small ones decide the uncertainty bound.

Constant features are dropped and the rest standardised; the ``N`` block of the
``inertia`` map is then weighted by ``w_N``.  The stored ``feature_scale`` includes that
weight, so ``(raw - feature_mean) / feature_scale`` reproduces the clustered features.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from .formulations import bias_model

__all__ = [
    "vech",
    "logm_spd",
    "raw_features",
    "FeatureScaler",
    "fit_kmeans",
    "KMeansResult",
    "max_chord_elbow",
    "smooth_chord_elbow",
    "ELBOW_RULES",
    "schedule_normalise",
    "group_mean",
    "sample_features",
]

def vech(A: np.ndarray) -> np.ndarray:
    """Upper-triangle entries of a batch of symmetric n x n matrices, (k, n, n) -> (k, n (n + 1) / 2)."""
    iu = np.triu_indices(A.shape[-1])
    return A[:, iu[0], iu[1]]


def logm_spd(M: np.ndarray) -> np.ndarray:
    """Matrix logarithm of a batch of symmetric positive-definite matrices via ``eigh``."""
    lam, V = np.linalg.eigh(M)
    return np.einsum("nij,nj,nkj->nik", V, np.log(lam), V)


def raw_features(M: np.ndarray, N: np.ndarray, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Unscaled features and a per-column weight.

    Parameters
    ----------
    M : ndarray, shape (k, n, n)
    N : ndarray, shape (k, n)
        Bias forces (or their velocity part ``N - G``), N and N m.
    kind : {"paper", "inertia"}

    Returns
    -------
    X : ndarray, shape (k, n (n + 1) / 2 + n)  (27 for n = 6)
    block : ndarray of int, same width
        0 for the inertia columns, 1 for the bias-force columns.
    """
    if kind == "paper":
        X = np.hstack([vech(M), N])
    elif kind == "inertia":
        X = np.hstack([vech(logm_spd(M)), N])
    else:
        raise InputError(f"unknown feature map {kind!r}")
    n = M.shape[-1]
    block = np.r_[np.zeros(n * (n + 1) // 2, int), np.ones(n, int)]
    return X, block


@dataclass(frozen=True)
class FeatureScaler:
    """Standardisation of the kept feature columns.

    Attributes
    ----------
    keep : ndarray of bool, shape (n (n + 1) / 2 + n,)
        Columns kept (non-constant and non-zero weight).
    mean, scale : ndarray, shape (f,)
        ``features = (X[:, keep] - mean) / scale``; ``scale`` includes the block weight.
    """

    keep: np.ndarray
    mean: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, X: np.ndarray, block: np.ndarray, w_n: float) -> "FeatureScaler":
        std = X.std(axis=0)
        weight = np.where(block == 1, w_n, 1.0)
        keep = (std > 1e-12 * np.maximum(1.0, np.abs(X).max(axis=0))) & (weight > 0)
        if not keep.any():
            raise InputError("every feature is constant: nothing to cluster")
        return cls(keep=keep, mean=X[:, keep].mean(axis=0), scale=std[keep] / weight[keep])

    def transform(self, X: np.ndarray) -> np.ndarray:
        return (X[:, self.keep] - self.mean) / self.scale


@dataclass(frozen=True)
class KMeansResult:
    labels: np.ndarray
    centroids: np.ndarray
    sse: float
    n_iter: int


def fit_kmeans(
    X: np.ndarray,
    k: int,
    *,
    seed: int,
    n_init: int = 1,
    max_iter: int = 300,
    method: str = "full",
    batch_size: int = 4096,
    key: str = "cluster.k",
) -> KMeansResult:
    """Seeded K-Means; ``sse`` is the within-cluster sum of squares; ``key`` is the config
    key that set ``k``, named in the error.

    Raises
    ------
    InputError
        ``k`` exceeds the number of samples, or a cluster came out empty.
    """
    n = len(X)
    if k > n:
        raise InputError(f"K = {k} exceeds the number of samples ({n}): lower {key}")
    from sklearn.cluster import KMeans, MiniBatchKMeans  # here: scikit-learn takes a second to import

    if method == "full":
        km = KMeans(n_clusters=k, n_init=n_init, max_iter=max_iter, random_state=seed)
    elif method == "minibatch":
        km = MiniBatchKMeans(
            n_clusters=k, n_init=n_init, max_iter=max_iter, batch_size=batch_size, random_state=seed
        )
    else:
        raise InputError(f"unknown K-Means method {method!r}")
    labels = km.fit_predict(X).astype(np.int64)
    counts = np.bincount(labels, minlength=k)
    if (counts == 0).any():
        distinct = len(np.unique(np.round(X, 12), axis=0))
        raise InputError(
            f"K-Means left {(counts == 0).sum()} of {k} clusters empty ({n} samples, {distinct} distinct "
            f"feature points): lower {key} or change the seed"
        )
    centroids = group_mean(X, labels, k)
    sse = float(((X - centroids[labels]) ** 2).sum())
    return KMeansResult(labels=labels, centroids=centroids, sse=sse, n_iter=int(getattr(km, "n_iter_", 0)))


def group_mean(values: np.ndarray, labels: np.ndarray, k: int) -> np.ndarray:
    """Per-cluster mean of ``values`` (n, ...) -> (k, ...), without a loop over samples.

    One weighted ``bincount`` over (cluster, column) bins: every sum is accumulated in
    sample order from 0, the same additions as ``np.add.at`` (same bits), 2-3x faster.
    """
    flat = values.reshape(len(values), -1)
    f = flat.shape[1]
    bins = (np.asarray(labels, np.int64)[:, None] * f + np.arange(f)).ravel()
    sums = np.bincount(bins, weights=flat.ravel(), minlength=k * f).reshape(k, f)
    counts = np.bincount(labels, minlength=k).astype(float)
    return (sums / counts[:, None]).reshape((k,) + values.shape[1:])


def max_chord_elbow(k: np.ndarray, sse: np.ndarray) -> int:
    """The elbow of a decreasing SSE(K) curve: farthest point below the chord.

    Both axes are scaled to [0, 1]; the chord joins the first and the last point; the
    elbow is the K whose point has the largest distance below it.  On a convex
    decreasing curve this is where the rate of decrease changes most.

    Parameters
    ----------
    k : ndarray of int, shape (m,)
        Increasing K values.
    sse : ndarray, shape (m,)

    Returns
    -------
    int
        The chosen K (an element of ``k``).
    """
    k = np.asarray(k, float)
    sse = np.asarray(sse, float)
    if len(k) < 3:
        raise InputError("the elbow rule needs at least 3 points")
    x = (k - k[0]) / (k[-1] - k[0])
    span = sse[0] - sse[-1]
    y = (sse - sse[-1]) / span if span != 0 else np.zeros_like(sse)
    # chord from (0, 1) to (1, 0): y = 1 - x; distance below it, up to a constant factor
    below = (1.0 - x) - y
    return int(k[int(np.argmax(below))])


def smooth_chord_elbow(k: np.ndarray, sse: np.ndarray) -> int:
    """The max-chord elbow of a smooth fit of the SSE curve.

    K-Means SSE curves of continuous data have no sharp knee: over a broad stretch
    every K is within a percent of the largest chord distance, so the raw rule picks
    whichever K the clustering noise (a few percent of SSE) favours.  Fitting
    ``log SSE`` as a quadratic in ``log K`` (three parameters for 50 points) removes
    that noise, and the chord distance of the fitted curve gives a K that is the same
    for full and mini-batch K-Means and across seeds.  Not for curves with a genuine
    sharp knee (well-separated blobs): use :func:`max_chord_elbow` there.
    """
    k = np.asarray(k, float)
    sse = np.asarray(sse, float)
    if len(k) < 4 or np.any(sse <= 0):
        return max_chord_elbow(k, sse)
    coef = np.polyfit(np.log(k), np.log(sse), 2)
    return max_chord_elbow(k, np.exp(np.polyval(coef, np.log(k))))


ELBOW_RULES = {"max-chord": max_chord_elbow, "max-chord-smooth": smooth_chord_elbow}


def schedule_normalise(schedule: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Scale each schedule variable to [0, 1] by its sampled range (constant ones to 0)."""
    span = np.where(high - low > 0, high - low, 1.0)
    return (schedule - low) / span


def sample_features(M, N, G, *, kind: str, w_n: float, bias: str) -> tuple[np.ndarray, FeatureScaler]:
    """Standardised features of the samples and the fitted scaler.

    ``N_v = N - G`` enters the ``inertia`` map when ``bias == "gravity"`` (gravity is then
    computed online, so clusters need not separate it); the ``paper`` map always uses N.
    """
    Nf = bias_model(bias).member_bias(N, G) if kind == "inertia" else N
    X, block = raw_features(M, Nf, kind)
    w = w_n if kind == "inertia" else 1.0
    scaler = FeatureScaler.fit(X, block, w)
    return scaler.transform(X), scaler
