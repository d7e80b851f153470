"""The ``local`` backend: joblib (loky) worker processes on this host.

With one worker (or one item) the items run in this process, one after the other.
Otherwise joblib runs them on ``n_jobs`` processes and yields results in item order;
large numpy arrays among the arguments are memory-mapped by joblib rather than copied
to every task.  Each call is limited to ``host cores // n_jobs`` BLAS threads (at least
one), so the workers together never oversubscribe the host.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Iterator, Sequence

from .base import Executor, MapStats, call_item, host_cores, register_backend

__all__ = ["LocalExecutor"]


class LocalExecutor(Executor):
    """Items on ``n_jobs`` local processes.

    Parameters
    ----------
    n_jobs : int, optional
        Worker processes for every map.  ``None``: each stage's own ``n_jobs`` setting
        (passed to :meth:`imap`), else 1.
    threads : int, optional
        BLAS threads per worker; ``None``: ``host cores // n_jobs``, at least 1.
    """

    backend = "local"

    def __init__(self, n_jobs: int | None = None, threads: int | None = None):
        super().__init__()
        self.n_jobs = n_jobs
        self.threads = threads

    @classmethod
    def from_settings(cls, settings) -> "LocalExecutor":
        """From an ``ExecutionConfig`` (``n_jobs``, ``threads_per_worker``)."""
        return cls(n_jobs=settings.n_jobs, threads=settings.threads_per_worker)

    def workers(self, n_jobs: int | None = None) -> int:
        return max(1, self.n_jobs or n_jobs or 1)

    def _run(self, fn: Callable, items: Sequence, shared: dict[str, Any], n_jobs: int | None,
             task: str) -> Iterator[tuple[int, Any]]:  # fmt: skip
        from joblib import Parallel, delayed

        n = self.workers(n_jobs)
        threads = self.threads or max(1, host_cores() // n)
        jobs = (delayed(call_item)(fn, item, threads, shared) for item in items)
        if n > 1 and len(items) > 1:
            results = Parallel(n_jobs=n, return_as="generator")(jobs)
        else:
            results = (f(*a, **kw) for f, a, kw in jobs)
        t0 = time.perf_counter()
        count = 0
        try:
            for i, res in enumerate(results):
                count += 1
                yield i, res
        finally:
            self.stats.append(MapStats(task, self.backend, count, min(n, max(1, len(items))), 0, 0.0,
                                       time.perf_counter() - t0))  # fmt: skip


register_backend("local", LocalExecutor.from_settings)
