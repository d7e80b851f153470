"""One parallel map for every stage that spreads work over chunks.

A stage hands an :class:`Executor` a function, a list of work items (a chunk of
clusters, a batch of Monte Carlo scenarios, one K of the elbow sweep) and the large
read-only data every item needs (``shared``); the executor calls
``fn(item, **shared)`` for every item, under a BLAS thread limit per worker, and
yields ``(index, result)`` pairs.  Callers place results by index, so nothing depends
on which worker ran an item or in which order items finished; randomness is keyed to
the item by the caller (cluster k uses ``seed + k``, scenario i ``mc_seed + i``).

Backends plug in by name (:data:`BACKENDS`): ``local`` (joblib/loky worker processes
on this host, :mod:`.local`) and ``dask`` (a Dask ``distributed`` cluster,
:mod:`.dask_backend`).  No stage knows which one runs it.
"""

from __future__ import annotations

from .base import (BACKENDS, Executor, LazyExecutor, MapStats, ProgressFn, call_item, host_cores, register_backend,
                   thread_budget)
from .local import LocalExecutor
from .settings import check_settings, open_executor, resolve_settings

__all__ = [
    "Executor",
    "LazyExecutor",
    "MapStats",
    "ProgressFn",
    "LocalExecutor",
    "BACKENDS",
    "register_backend",
    "call_item",
    "thread_budget",
    "host_cores",
    "open_executor",
    "check_settings",
    "resolve_settings",
]
