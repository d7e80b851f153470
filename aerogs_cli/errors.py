"""Typed errors raised by the library.

The library never prints or exits.  It raises one of these; the command-line layer
maps each class to an exit code and prints its message as one line.

Exit codes
----------
0 success, 1 a check failed (:class:`CheckFailed`), 2 bad input
(:class:`ConfigError`, :class:`ArtifactError`, :class:`InputError`) or an execution
backend that cannot run the work (:class:`ExecutionError`, :class:`SchedulerLost`).
"""

from __future__ import annotations

__all__ = [
    "AerogsError",
    "InputError",
    "ConfigError",
    "ArtifactError",
    "CheckFailed",
    "DivergenceError",
    "LockError",
    "CompilerError",
    "ExecutionError",
    "SchedulerLost",
    "StaleInputError",
    "StorageError",
    "os_error_message",
]


class AerogsError(Exception):
    """Base class of every error the library raises on purpose."""

    exit_code = 2


class InputError(AerogsError, ValueError):
    """Bad user input that is not a config file or an artifact (e.g. a bad option)."""

    exit_code = 2


class ConfigError(InputError):
    """The configuration file is missing, unparsable or invalid."""

    exit_code = 2


class ArtifactError(InputError):
    """An artifact is missing, truncated, corrupt, of the wrong stage or schema."""

    exit_code = 2


class LockError(InputError):
    """Another aerogs process holds the artifacts folder."""

    exit_code = 2


class CompilerError(InputError):
    """The compiled engine cannot be built: no C compiler, or the compiler failed."""


class StaleInputError(InputError):
    """An input artifact is out of date with the config (remake it, or ``--allow-stale``)."""

    exit_code = 2


class StorageError(InputError):
    """A file or folder cannot be created, read or written (permissions, an immutable or
    read-only folder, a file where a folder should be, a full disk)."""

    exit_code = 2


def os_error_message(exc: OSError, what: str = "", path=None) -> str:
    """One line for an operating-system error, naming the path and what was being done.

    Parameters
    ----------
    exc : OSError
    what : str
        What was being attempted ("create the artifacts folder"), optional.
    path : path-like, optional
        The path to name when ``exc`` carries none.
    """
    import errno

    where = path if path is not None else (exc.filename or "")
    reasons = {
        errno.EACCES: "permission denied",
        errno.EPERM: "operation not permitted (is it immutable, chattr +i?)",
        errno.EROFS: "read-only file system",
        errno.ENOTDIR: "a part of the path is a file, not a folder",
        errno.EEXIST: "exists and is not a folder",
        errno.EISDIR: "is a folder, not a file",
        errno.ENOSPC: "no space left on the device",
        errno.ENOENT: "no such file or folder",
    }
    reason = reasons.get(exc.errno, (exc.strerror or type(exc).__name__).lower())
    head = f"cannot {what} " if what else ""
    return f"{head}{where}: {reason}".strip()


class CheckFailed(AerogsError):
    """A design check failed (e.g. a cluster's beta is below ``beta_min``)."""

    exit_code = 1


class DivergenceError(CheckFailed):
    """A closed-loop simulation diverged.

    Attributes
    ----------
    time : float
        Simulation time of the first non-finite or out-of-envelope state, s.
    state : numpy.ndarray
        The last finite state ``[q, q_dot]`` before divergence, shape (12,).
    """

    exit_code = 1

    def __init__(self, message: str, time: float = float("nan"), state=None):
        super().__init__(message)
        self.time = time
        self.state = state


class ExecutionError(AerogsError):
    """The execution backend cannot run the work: a scheduler that cannot be reached,
    refused security settings, workers that run other software versions, a task that
    keeps killing its workers."""

    exit_code = 2


class SchedulerLost(ExecutionError):
    """The connection to a Dask scheduler was lost in the middle of a stage.

    Attributes
    ----------
    address : str
        The scheduler's address.
    finished : int
        Work items of the interrupted map that had finished (their checkpoints, where
        the stage keeps them, remain).
    total : int
        Work items of the map.
    """

    exit_code = 2

    def __init__(self, message: str, address: str = "", finished: int = 0, total: int = 0):
        super().__init__(message)
        self.address = address
        self.finished = finished
        self.total = total
