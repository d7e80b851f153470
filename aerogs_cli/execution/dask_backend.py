"""The ``dask`` backend: the work items of a map as tasks on a Dask ``distributed`` cluster.

One map is:

1. the shared data (samples, cluster models, the controller) scattered once to every
   worker (``Client.scatter(..., broadcast=True)``), so each task carries only its
   small item;
2. one task per item, with a key naming the map and the item, submitted at once;
3. results collected as they complete (``as_completed``) and yielded with the item's
   index, so nothing depends on which worker ran what or in which order.

Faults: the scheduler reschedules the tasks of a worker that dies (up to
``distributed.scheduler.allowed-failures`` times per task); if the lost worker held the
last copy of the shared data, the data are scattered again and the unfinished items
resubmitted.  A lost scheduler connection stops the map with :class:`SchedulerLost`
once the client gives up reconnecting (``connect_timeout``); what the caller has
already received (and checkpointed) stays valid.

While the executor is open, log records of ``distributed`` are kept in
:attr:`DaskExecutor.log` instead of being printed (the library never prints).
"""

from __future__ import annotations

import logging
import pickle
import re
import time
import uuid
from concurrent.futures import CancelledError
from typing import Any, Callable, Iterator, Sequence

from ..core.errors import ExecutionError, SchedulerLost
from .base import Executor, MapStats, call_item

__all__ = ["DaskExecutor", "worker_versions"]

#: at most this many rounds of re-scattering lost shared data per map
MAX_RESCATTER = 3


def _call_kw(fn: Callable, item: Any, threads: int, **shared: Any) -> Any:
    # shared values arrive as keyword arguments, so Dask resolves their futures
    return call_item(fn, item, threads, shared)


def worker_versions() -> dict[str, str]:
    """Versions that decide the numbers a task produces (run on each worker and here)."""
    import platform

    import numpy
    import scipy
    import sklearn

    from .. import __version__

    return {"aerogs": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "scikit-learn": sklearn.__version__}  # fmt: skip


class _LogCapture(logging.Handler):
    """Keeps the records of Dask's loggers instead of letting their handlers print them.

    ``distributed`` gives several of its loggers (and tornado's) their own stderr handler
    with propagation off; each of them gets this handler in their place until
    :meth:`stop`.
    """

    PREFIXES = ("distributed", "tornado")

    def __init__(self):
        super().__init__(logging.DEBUG)
        self.records: list[str] = []
        self._saved: dict[str, tuple] = {}

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(f"{record.levelname} {record.name}: {record.getMessage()}")

    def start(self) -> "_LogCapture":
        names = [n for n in list(logging.root.manager.loggerDict) if n.split(".")[0] in self.PREFIXES]
        for name in sorted(set(names) | set(self.PREFIXES)):
            logger = logging.getLogger(name)
            if not logger.handlers and name not in self.PREFIXES:
                continue
            self._saved[name] = (list(logger.handlers), logger.propagate)
            for h in list(logger.handlers):
                logger.removeHandler(h)
            logger.addHandler(self)
            logger.propagate = False
        return self

    def stop(self) -> None:
        for name, (handlers, propagate) in self._saved.items():
            logger = logging.getLogger(name)
            logger.removeHandler(self)
            for h in handlers:
                logger.addHandler(h)
            logger.propagate = propagate
        self._saved = {}


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "map"


class DaskExecutor(Executor):
    """Maps on a Dask cluster through a connected ``distributed.Client``.

    Parameters
    ----------
    client : distributed.Client
    threads : int
        BLAS threads per task.
    address : str
        The scheduler's address (for messages).
    cluster : distributed.LocalCluster, optional
        A cluster this executor started and closes with itself.
    logs : _LogCapture, optional
        A started capture of the ``distributed`` log (one is started otherwise).
    owns_client : bool
        Close ``client`` with the executor (False for a client the caller manages).

    Attributes
    ----------
    log : list of str
        The ``distributed`` log records seen while the executor was open.
    """

    backend = "dask"

    def __init__(self, client, *, threads: int = 1, address: str = "", cluster=None, logs: _LogCapture | None = None,
                 owns_client: bool = True):  # fmt: skip
        super().__init__()
        self.client = client
        self.owns_client = owns_client
        self.threads = threads
        self.address = address or str(client.scheduler.address)
        self.cluster = cluster
        self._logs = logs if logs is not None else _LogCapture().start()
        self.log = self._logs.records

    # -- opening ----------------------------------------------------------------------
    @classmethod
    def from_settings(cls, settings) -> "DaskExecutor":
        """Connect to ``settings.address`` (or start a LocalCluster on 127.0.0.1).

        Raises
        ------
        ExecutionError
            Refused address or security settings, a scheduler that cannot be reached
            within ``connect_timeout``, no workers, or workers running other versions.
        """
        from .settings import check_address

        threads = settings.threads_per_worker or 1
        if settings.address is None:
            return cls.local_cluster(settings.dask_workers, threads=threads, timeout=settings.connect_timeout)
        address, tls = check_address(settings)
        import distributed
        from distributed.security import Security

        security = None
        if tls is not None:
            security = Security(tls_ca_file=tls["ca_file"], tls_client_cert=tls["cert"], tls_client_key=tls["key"],
                                require_encryption=True)  # fmt: skip
        logs = _LogCapture().start()
        try:
            client = cls._connect(distributed, address, security, settings.connect_timeout)
        except BaseException:
            logs.stop()
            raise
        ex = cls(client, threads=threads, address=address, logs=logs)
        try:
            ex.check_workers(settings.connect_timeout)
        except BaseException:
            ex.close()
            raise
        return ex

    @staticmethod
    def _connect(distributed, address: str, security, timeout: float):
        try:
            return distributed.Client(address, security=security, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            text = str(exc).lower()
            if any(w in text for w in ("certificate", "ssl", "tls", "handshake")):
                reason = "TLS handshake refused (check the CA, certificate and key)"
            elif "reset by peer" in text or "stream is closed" in text:
                reason = "the scheduler closed the connection (a tls:// scheduler refuses plain tcp://)"
            elif isinstance(exc, TimeoutError) or "timed out" in text:
                reason = f"no answer within {timeout:g} s"
            else:
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ExecutionError(f"cannot connect to the Dask scheduler at {address}: {reason}") from None

    @classmethod
    def local_cluster(cls, n_workers: int, *, threads: int = 1, timeout: float = 60.0) -> "DaskExecutor":
        """Start a ``LocalCluster`` of ``n_workers`` single-threaded processes on 127.0.0.1."""
        import distributed

        logs = _LogCapture().start()
        try:
            cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                               host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                               silence_logs=logging.CRITICAL)  # fmt: skip
            client = distributed.Client(cluster, set_as_default=False, timeout=timeout)
        except BaseException:
            logs.stop()
            raise
        return cls(client, threads=threads, address=cluster.scheduler_address, cluster=cluster, logs=logs)

    def check_workers(self, timeout: float) -> None:
        """Wait for a first worker, then refuse workers running other software versions."""
        try:
            self.client.wait_for_workers(1, timeout=timeout)
        except (TimeoutError, OSError):
            raise ExecutionError(f"the Dask scheduler at {self.address} has no workers (waited {timeout:g} s)") from None
        here = worker_versions()
        try:
            there = self.client.run(worker_versions)
        except Exception as exc:  # noqa: BLE001 - a worker that cannot import aerogs_cli
            raise ExecutionError(
                f"the workers of {self.address} cannot run aerogs ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                "install this aerogs version on them"
            ) from None
        for worker, versions in sorted(there.items()):
            diff = [f"{k} {versions.get(k)} (here {v})" for k, v in here.items() if versions.get(k) != v]
            if diff:
                raise ExecutionError(f"worker {worker} runs " + ", ".join(diff) + ": results would not be reproducible")

    # -- Executor ---------------------------------------------------------------------
    def workers(self, n_jobs: int | None = None) -> int:
        try:
            return max(1, sum(self.client.nthreads().values()))
        except Exception:  # noqa: BLE001 - lost connection: report one
            return 1

    def describe(self) -> str:
        where = "LocalCluster on 127.0.0.1" if self.cluster is not None else f"scheduler {self.address}"
        return f"dask ({where}, {self.workers()} worker threads)"

    @property
    def dashboard_link(self) -> str | None:
        """The scheduler's dashboard page, if it answers (it needs bokeh on the scheduler)."""
        import urllib.request

        try:
            if "dashboard" not in self.client.scheduler_info(n_workers=0).get("services", {}):
                return None
            link = self.client.dashboard_link
            with urllib.request.urlopen(link, timeout=2) as r:  # noqa: S310 - the scheduler's own http URL
                page = r.read(4096)
            return None if b"needs bokeh" in page else link  # without bokeh the page says so
        except Exception:  # noqa: BLE001 - no dashboard, or unreachable
            return None

    def close(self) -> None:
        try:
            if self.owns_client:
                self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()
                self.cluster = None
            self._logs.stop()

    def _lost(self, finished: int, total: int) -> SchedulerLost:
        return SchedulerLost(
            f"lost the Dask scheduler at {self.address} ({finished} of {total} work items finished; "
            "finished checkpoints are kept: rerun to resume)",
            address=self.address, finished=finished, total=total,
        )  # fmt: skip

    def _connected(self) -> bool:
        return self.client.status == "running"

    def _scatter(self, shared: dict[str, Any], done: int, total: int) -> dict[str, Any]:
        names = list(shared)
        if not names:
            return {}
        try:
            futures = self.client.scatter([shared[n] for n in names], broadcast=True, hash=False)
        except (OSError, CancelledError, TimeoutError):
            raise self._lost(done, total) from None
        return dict(zip(names, futures))

    def _run(self, fn: Callable, items: Sequence, shared: dict[str, Any], n_jobs: int | None,
             task: str) -> Iterator[tuple[int, Any]]:  # fmt: skip
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        n = len(items)
        if n == 0:
            return
        if not self._connected():
            raise self._lost(0, n)
        nbytes = sum(len(pickle.dumps(v, protocol=pickle.HIGHEST_PROTOCOL)) for v in shared.values())
        workers = self.workers()
        t0 = time.perf_counter()
        remote = self._scatter(shared, 0, n)
        transfer = time.perf_counter() - t0
        tag = f"aerogs-{_slug(task)}-{uuid.uuid4().hex[:8]}"

        def submit(i: int, attempt: int):
            key = f"{tag}-{i}" + (f"-retry{attempt}" if attempt else "")
            return self.client.submit(_call_kw, fn, items[i], self.threads, key=key, pure=False, **remote)

        t1 = time.perf_counter()
        index = {}
        try:
            for i in range(n):
                index[submit(i, 0)] = i
        except (OSError, CancelledError, TimeoutError):
            raise self._lost(0, n) from None
        pending = as_completed(list(index), loop=self.client.loop)
        finished, rounds, retried = 0, 0, 0
        try:
            for fut in pending:
                i = index.pop(fut, None)
                if i is None:  # a future cancelled when its items were resubmitted
                    continue
                try:
                    res = fut.result()
                except KilledWorker as exc:
                    raise ExecutionError(
                        f"{task or 'a task'}: item {i} killed {exc.allowed_failures + 1} Dask workers in a row "
                        f"(scheduler {self.address}); giving up"
                    ) from None
                except CancelledError:
                    if not self._connected():
                        raise self._lost(finished, n) from None
                    # the shared data went with a dead worker: send them again, resubmit
                    rounds += 1
                    if rounds > MAX_RESCATTER:
                        raise ExecutionError(f"{task or 'a map'}: shared data lost {rounds} times on {self.address}; giving up") from None
                    t2 = time.perf_counter()
                    remote = self._scatter(shared, finished, n)
                    transfer += time.perf_counter() - t2
                    redo = [i] + list(index.values())
                    for f in list(index):
                        f.cancel()
                    index.clear()
                    for j in redo:
                        new = submit(j, rounds)
                        index[new] = j
                        pending.add(new)
                    retried += len(redo)
                    continue
                except (OSError, TimeoutError):
                    raise self._lost(finished, n) from None
                finished += 1
                fut.release()
                yield i, res
        finally:
            for f in list(index):
                try:
                    f.cancel()
                except Exception:  # noqa: BLE001 - the connection may be gone
                    pass
            for f in remote.values():
                try:
                    f.release()
                except Exception:  # noqa: BLE001
                    pass
            self.stats.append(MapStats(task, self.backend, finished, workers, nbytes, transfer,
                                       time.perf_counter() - t1, retried))  # fmt: skip
