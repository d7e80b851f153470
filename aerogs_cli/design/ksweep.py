"""The K sweep: SSE(K), the elbow, and the certifiable K (``elbow`` stage).

For every K of the sweep the samples are clustered (seeded, so the result does not
depend on how many workers run the sweep), the within-cluster SSE is recorded, and the
multiplicative bound gamma_m of every cluster is computed.  The *elbow* is picked by a
rule of :data:`~aerogs_cli.design.clustering.ELBOW_RULES` (by default the chord rule on a smooth
fit of the curve); the *certifiable K* is the smallest K of
the sweep from which on every K's largest gamma_m is below the target: the number the
robust design needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .bounds import gamma_m_only
from .clustering import ELBOW_RULES, fit_kmeans, group_mean
from ..execution import Executor, LocalExecutor

__all__ = ["ElbowSweep", "elbow_sweep", "certifiable_k"]


@dataclass(frozen=True)
class ElbowSweep:
    """Result of the sweep.

    Attributes
    ----------
    k : ndarray of int, shape (m,)
    sse : ndarray, shape (m,)
        Within-cluster sum of squared (standardised) feature distances.
    gamma_m_max, gamma_m_median : ndarray, shape (m,)
        Largest and median cluster bound at each K.
    chosen_k : int
        The elbow.
    certifiable_k : int
        Smallest swept K from which on every swept K has ``gamma_m_max < target`` (the
        bound is not monotone in K: a K with a larger one failing is not certifiable);
        -1 when the last K fails.
    """

    k: np.ndarray
    sse: np.ndarray
    gamma_m_max: np.ndarray
    gamma_m_median: np.ndarray
    chosen_k: int
    certifiable_k: int


def _one_k(k, *, X, M, Minv, seed, method, n_init, batch_size, bound_kw):
    """SSE and gamma_m spread at one K (a work item of :func:`elbow_sweep`)."""
    km = fit_kmeans(X, k, seed=seed, n_init=n_init, method=method, batch_size=batch_size, key="elbow.k_max")
    M_hat = group_mean(M, km.labels, k)
    gm = gamma_m_only(M, Minv, km.labels, M_hat, **bound_kw)
    return km.sse, float(gm.max()), float(np.median(gm))


def elbow_sweep(
    X: np.ndarray,
    M: np.ndarray,
    ks: tuple[int, ...],
    *,
    seed: int,
    method: str,
    n_init: int,
    batch_size: int,
    formulation: str,
    percentile: float,
    nominal: str,
    gamma_m_target: float,
    rule: str,
    n_jobs: int = 1,
    progress: Callable[[str, int, int], None] | None = None,
    executor: Executor | None = None,
) -> ElbowSweep:
    """Cluster the features for every K and record SSE and the gamma_m spread.

    Parameters
    ----------
    X : ndarray, shape (n, f)
        Standardised features.
    M : ndarray, shape (n, 6, 6)
        The samples' inertia matrices (for the bounds).
    ks : tuple of int
        Swept K values, increasing.
    n_jobs : int
        Local worker processes when ``executor`` does not fix them; each K is seeded
        identically whatever runs it.
    executor : Executor, optional
        Runs the K values (default: local processes); ``X``, ``M`` and ``M^-1`` are the
        shared data of the map.
    """
    Minv = np.linalg.inv(M)
    bound_kw = dict(formulation=formulation, percentile=percentile, nominal=nominal)
    shared = dict(X=X, M=M, Minv=Minv, seed=seed, method=method, n_init=n_init, batch_size=batch_size,
                  bound_kw=bound_kw)  # fmt: skip
    executor = executor if executor is not None else LocalExecutor()
    # largest K first: its clustering costs most, so the cheap ones fill the workers' last gaps
    # (each K is seeded on its own: the order changes nothing but the balance)
    results = executor.map(_one_k, ks[::-1], shared=shared, n_jobs=n_jobs, task="elbow", progress=progress)[::-1]
    sse, gmax, gmed = (np.asarray(v, float) for v in zip(*results))
    k = np.asarray(ks, dtype=np.int64)
    return ElbowSweep(
        k=k,
        sse=sse,
        gamma_m_max=gmax,
        gamma_m_median=gmed,
        chosen_k=ELBOW_RULES[rule](k, sse),
        certifiable_k=certifiable_k(k, gmax, gamma_m_target),
    )


def certifiable_k(k: np.ndarray, gamma_m_max: np.ndarray, target: float) -> int:
    """The smallest K such that it and every larger swept K have ``gamma_m_max < target``.

    Parameters
    ----------
    k : ndarray of int, shape (m,), increasing
    gamma_m_max : ndarray, shape (m,)
    target : float

    Returns
    -------
    int
        -1 when the largest K fails.
    """
    ok = np.asarray(gamma_m_max) < target
    if not ok[-1]:
        return -1
    bad = np.flatnonzero(~ok)
    return int(k[bad[-1] + 1]) if len(bad) else int(k[0])
