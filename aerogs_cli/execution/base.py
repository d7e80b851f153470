"""The executor interface, its cost record and the backend registry (see :mod:`aerogs_cli.execution`)."""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Iterable, Iterator, Sequence

from threadpoolctl import threadpool_limits

from ..core.registry import Registry

__all__ = [
    "Executor",
    "LazyExecutor",
    "MapStats",
    "ProgressFn",
    "BACKENDS",
    "register_backend",
    "call_item",
    "host_cores",
    "thread_budget",
]

ProgressFn = Callable[[str, int, int], None]


def host_cores() -> int:
    """CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


#: Threads the work item running in this thread may use (set by :func:`call_item`).
_BUDGET: ContextVar[int | None] = ContextVar("aerogs_thread_budget", default=None)


def thread_budget() -> int:
    """Threads the current code may run at once: the work item's share of its worker
    (inside :func:`call_item`), else every core of the host.  The compiled closed loop's
    scenario threads follow it, like the BLAS threads."""
    n = _BUDGET.get()
    return host_cores() if n is None else max(1, int(n))


def call_item(fn: Callable, item: Any, threads: int, shared: dict[str, Any]) -> Any:
    """``fn(item, **shared)`` with at most ``threads`` BLAS/OpenMP threads, and as many
    threads of our own compiled code (:func:`thread_budget`); runs on a worker."""
    token = _BUDGET.set(threads)
    try:
        with threadpool_limits(threads):
            return fn(item, **shared)
    finally:
        _BUDGET.reset(token)


@dataclass(frozen=True)
class MapStats:
    """What one :meth:`Executor.imap` call cost.

    Attributes
    ----------
    task : str
        The progress label of the map.
    backend : str
    n_items : int
        Items run (items taken from checkpoints are not counted).
    workers : int
        Workers the map could use.
    shared_bytes : int
        Size of the shared data (pickled), bytes; sent once per worker on ``dask``.
    transfer_s : float
        Wall time spent sending the shared data to the workers, s (0 for ``local``,
        where joblib memory-maps large arrays).
    compute_s : float
        Wall time from the first submission to the last result, s.
    retried : int
        Items resubmitted after their shared data was lost with a worker.
    """

    task: str
    backend: str
    n_items: int
    workers: int
    shared_bytes: int
    transfer_s: float
    compute_s: float
    retried: int = 0


class Executor(ABC):
    """Maps a function over work items on some set of workers.

    Subclasses implement :meth:`_run`; the public :meth:`imap` and :meth:`map` add the
    progress reports.  An executor is a context manager; :meth:`close` releases what it
    holds (a client connection, a cluster it started).
    """

    #: backend name, as in the ``[execution] backend`` setting
    backend: ClassVar[str] = ""

    def __init__(self) -> None:
        self.stats: list[MapStats] = []

    # -- to implement -----------------------------------------------------------------
    @abstractmethod
    def _run(self, fn: Callable, items: Sequence, shared: dict[str, Any], n_jobs: int | None,
             task: str) -> Iterator[tuple[int, Any]]:  # fmt: skip
        """Yield ``(index, fn(items[index], **shared))`` for every item, in any order."""

    @abstractmethod
    def workers(self, n_jobs: int | None = None) -> int:
        """How many items can run at once (``n_jobs`` is the stage's own setting)."""

    def describe(self) -> str:
        """One line naming the backend and its workers (no secrets)."""
        return f"{self.backend} ({self.workers()} workers)"

    @property
    def dashboard_link(self) -> str | None:
        """URL of a live dashboard of the run, when the backend has one."""
        return None

    def close(self) -> None:
        """Release workers or connections this executor holds."""

    # -- public -----------------------------------------------------------------------
    def imap(
        self,
        fn: Callable,
        items: Iterable,
        *,
        shared: dict[str, Any] | None = None,
        n_jobs: int | None = None,
        task: str = "",
        progress: ProgressFn | None = None,
        done: int = 0,
        total: int | None = None,
    ) -> Iterator[tuple[int, Any]]:
        """Run ``fn(item, **shared)`` for every item; yield ``(index, result)`` as each finishes.

        Parameters
        ----------
        fn : callable
            A module-level function (it is pickled to the workers).
        items : iterable
            Small work descriptions (indices, seeds, scenario configs).
        shared : dict, optional
            Large read-only keyword arguments common to every item (arrays, models);
            sent once per worker where the backend moves data.
        n_jobs : int, optional
            The stage's own worker count, used by backends that start local workers
            when the executor itself does not fix one.
        task : str
            Label of the ``progress`` reports.
        progress : callable, optional
            ``progress(task, done, total)``, called before the first item and after each.
        done, total : int
            Items already finished elsewhere (e.g. resumed from checkpoints) and the
            stage's total; ``total`` defaults to ``done + len(items)``.

        Yields
        ------
        (int, object)
            The item's index in ``items`` and its result.  The order is the order of
            completion; place results by index.
        """
        items = list(items)
        total = done + len(items) if total is None else total
        if progress is not None:
            progress(task, done, total)
        for i, res in self._run(fn, items, dict(shared or {}), n_jobs, task):
            done += 1
            if progress is not None:
                progress(task, done, total)
            yield i, res

    def map(self, fn: Callable, items: Iterable, **kwargs) -> list:
        """Results of :meth:`imap` in item order (a list as long as ``items``)."""
        items = list(items)
        out: list = [None] * len(items)
        for i, res in self.imap(fn, items, **kwargs):
            out[i] = res
        return out

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: backend name -> factory ``(settings) -> Executor``; settings are an ``ExecutionConfig``
BACKENDS: Registry[Callable[..., Executor]] = Registry("execution backend")


def register_backend(name: str, factory: Callable[..., Executor]) -> None:
    """Make ``[execution] backend = name`` build its executor with ``factory(settings)``.

    Raises
    ------
    ValueError
        Another factory has that name (a taken name is refused, as in every registry).
    """
    BACKENDS.register(name, factory)



class LazyExecutor(Executor):
    """An executor opened on first use (so a stage without parallel maps, or a run of
    fresh stages, never starts or contacts a cluster).

    Parameters
    ----------
    factory : callable
        ``() -> Executor``, called once, at the first map.
    backend : str
        The backend ``factory`` opens (known before opening).
    on_open : callable, optional
        ``on_open(executor)``, called once the executor is open.
    """

    def __init__(self, factory: Callable[[], Executor], backend: str, on_open: Callable[[Executor], None] | None = None):
        # no super().__init__(): ``stats`` is the opened executor's
        self._factory = factory
        self._backend = backend
        self._on_open = on_open
        self._inner: Executor | None = None

    @property
    def backend(self) -> str:  # type: ignore[override]
        return self._backend

    @property
    def opened(self) -> bool:
        return self._inner is not None

    @property
    def inner(self) -> Executor:
        """The opened executor (opened now if needed)."""
        if self._inner is None:
            self._inner = self._factory()
            if self._on_open is not None:
                self._on_open(self._inner)
        return self._inner

    @property
    def stats(self) -> list[MapStats]:  # type: ignore[override]
        return self._inner.stats if self._inner is not None else []

    def _run(self, fn, items, shared, n_jobs, task):
        return self.inner._run(fn, items, shared, n_jobs, task)

    def workers(self, n_jobs: int | None = None) -> int:
        return self.inner.workers(n_jobs)

    def describe(self) -> str:
        return self.inner.describe()

    @property
    def dashboard_link(self) -> str | None:
        return self.inner.dashboard_link if self._inner is not None else None

    def close(self) -> None:
        if self._inner is not None:
            self._inner.close()
