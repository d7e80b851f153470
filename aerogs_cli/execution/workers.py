"""Worker processes that never outlive the process that started them.

joblib's loky workers are reused between calls and, when their parent dies without
shutting them down (SIGKILL, the OOM killer), they wait for work that never comes, for
the idle timeout (300 s) and more: a killed ``tune`` with two workers left two workers
and two helpers running for about six minutes.  :func:`workers_exit_with_parent` sets
joblib's default backend to loky with an initializer that starts, in every worker, a
daemon thread watching the parent process; when the parent is gone (the worker has been
re-parented), the worker exits at once.  On Linux the kernel is asked, in addition, to
send the worker SIGKILL when its parent dies (``PR_SET_PDEATHSIG``).

Shutting the workers down (after an error in a work item, or Ctrl-C) must not depend on
an external program either: without psutil, loky finds a worker's children with
``pgrep -P`` and, where ``pgrep`` is missing (no procps), its fallback fails and the
process waits forever for workers it never stopped.  :func:`kill_process_tree` reads
the process tree from ``/proc`` instead and is installed in loky's place.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

__all__ = ["workers_exit_with_parent", "watch_parent", "kill_process_tree", "children_of", "POLL_S"]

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


def children_of(pid: int) -> list[int]:
    """The pids of the live children of ``pid``, read from ``/proc`` (no external program)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:  # gone meanwhile
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # after the command name, which may hold spaces
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(d.name))
    return out


def kill_process_tree(pid: int) -> None:
    """SIGKILL the descendants of ``pid`` (deepest first), then ``pid`` itself."""
    for child in children_of(pid):
        kill_process_tree(child)
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _stop_workers_without_pgrep() -> None:
    """Make loky stop its workers through :func:`kill_process_tree` (it uses psutil when
    installed, else ``pgrep``).  Nothing changes where ``/proc`` is missing."""
    if not Path("/proc/self/stat").exists():
        return
    try:
        from joblib.externals.loky.backend import utils
    except ImportError:
        return
    if getattr(utils, "_posix_recursive_kill", None) is not kill_process_tree:
        utils._posix_recursive_kill = kill_process_tree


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

    _stop_workers_without_pgrep()
    with parallel_config(backend="loky", initializer=watch_parent, initargs=(os.getpid(),),
                         idle_worker_timeout=idle_timeout):  # fmt: skip
        yield
