"""Typed errors raised by the library.

The library never prints or exits.  It raises one of these; the command-line layer
maps each class to an exit code and prints its message as one line.

Exit codes
----------
0 success, 1 a check failed (:class:`CheckFailed`), 2 bad input
(:class:`ConfigError`, :class:`ArtifactError`, :class:`InputError`) or an execution
backend that cannot run the work (:class:`ExecutionError`, :class:`SchedulerLost`),
3 a bug (:class:`InternalError`: e.g. a stage that breaks its declared contract,
:class:`StageContractError`).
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
    "InternalError",
    "Terminated",
    "StageContractError",
    "StageGraphError",
    "UndeclaredRead",
    "ConfigWriteError",
    "UndeclaredOutput",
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


class Terminated(KeyboardInterrupt):
    """The process was asked to stop (SIGTERM, as ``timeout`` or a service manager send):
    handled like Ctrl-C (temporary files removed, workers stopped), exit 143."""

    exit_code = 143


class InternalError(AerogsError):
    """A bug in aerogs or in a stage module, not a problem with the user's input (exit 3)."""

    exit_code = 3


class StageContractError(InternalError):
    """A stage broke the contract it declares (:class:`aerogs_cli.pipeline.StageSpec`), or
    the declarations themselves do not hold together.

    Attributes
    ----------
    stage : str
        The stage at fault ("" when the fault is not one stage's).
    """

    def __init__(self, message: str, stage: str = ""):
        super().__init__(message)
        self.stage = stage

    def __reduce__(self):  # raised in worker processes too: keep the attributes
        return (type(self), (str(self), self.stage))


class StageGraphError(StageContractError):
    """The declared stages do not form a pipeline: an input, peek or ordering names an
    unknown stage, or the declared inputs make a cycle."""


class UndeclaredRead(StageContractError):
    """A stage's builder read something it did not declare: a config section or value
    outside its ``sections`` (and ``ignore``), an input outside its ``inputs`` (or not
    chosen for this config), or an artifact outside its ``peeks``.

    Attributes
    ----------
    stage : str
    field : str
        What was read: a dotted config path (``"bound.percentile"``) or a stage name.
    kind : {"config", "input", "peek"}
    """

    def __init__(self, message: str, stage: str = "", field: str = "", kind: str = "config"):
        super().__init__(message, stage)
        self.field = field
        self.kind = kind

    def __reduce__(self):
        return (type(self), (str(self), self.stage, self.field, self.kind))


class ConfigWriteError(StageContractError):
    """A stage's builder tried to change its config (the config a stage sees is read-only).

    Attributes
    ----------
    stage : str
    field : str
        The dotted config path written.
    """

    def __init__(self, message: str, stage: str = "", field: str = ""):
        super().__init__(message, stage)
        self.field = field

    def __reduce__(self):
        return (type(self), (str(self), self.stage, self.field))


class UndeclaredOutput(StageContractError):
    """A stage wrote a figure or report it does not declare in its ``outputs``."""
