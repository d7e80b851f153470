"""Worker processes that never outlive the process that started them.

joblib's loky workers are reused between calls and, when their parent dies without
shutting them down (SIGKILL, the OOM killer), they wait for work that never comes, for
the idle timeout (300 s) and more: a killed ``tune`` with two workers left two workers
and two helpers running for about six minutes.  :func:`workers_exit_with_parent` sets
joblib's default backend to loky with an initializer that starts, in every worker, a
daemon thread watching the parent process; when the parent is gone (the worker has been
re-parented), the worker exits at once.  On Linux the kernel is asked, in addition, to
send the worker SIGKILL when its parent dies (``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import os
import threading
import time
from contextlib import contextmanager
from typing import Iterator

__all__ = ["workers_exit_with_parent", "watch_parent", "POLL_S"]

#: Seconds between two checks of the parent in a worker.
POLL_S = 0.2


def _parent_death_signal() -> None:
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux, or no libc: the watcher thread remains
        pass


def watch_parent(parent_pid: int) -> None:
    """Exit this process as soon as ``parent_pid`` is no longer its parent (loky initializer).

    Parameters
    ----------
    parent_pid : int
        The pid of the process that starts the workers.
    """
    if os.getppid() != parent_pid:  # the parent died before this worker started
        os._exit(1)
    _parent_death_signal()

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(POLL_S)

    threading.Thread(target=watch, name="aerogs-parent-watch", daemon=True).start()


@contextmanager
def workers_exit_with_parent(idle_timeout: float = 60.0) -> Iterator[None]:
    """Within the block, joblib's process workers exit with this process.

    Parameters
    ----------
    idle_timeout : float
        Seconds an idle worker waits for more work before it exits (joblib's default
        is 300).
    """
    from joblib import parallel_config

    with parallel_config(backend="loky", initializer=watch_parent, initargs=(os.getpid(),),
                         idle_worker_timeout=idle_timeout):  # fmt: skip
        yield
