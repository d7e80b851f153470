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

import re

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
    "DesignRefused",
    "InconsistentDesign",
    "UncertifiedDesign",
    "FailedDesign",
    "StorageError",
    "InternalError",
    "Terminated",
    "StageContractError",
    "StageGraphError",
    "UndeclaredRead",
    "ConfigWriteError",
    "UndeclaredOutput",
    "os_error_message",
    "shorten",
    "VALUE_CHARS",
]

#: Longest run of non-blank characters an error message echoes whole (a value, a key).
VALUE_CHARS = 60

_LONG_RUN = re.compile(r"\S{%d,}" % (VALUE_CHARS + 1))


def shorten(text: str, limit: int = VALUE_CHARS) -> str:
    """``text`` with every run of more than ``limit`` non-blank characters cut to its first
    ``limit - 3`` and ``...``, then its length (``'xxxx...' (100,002 characters)``), so that
    a 100,000-character value does not fill the terminal."""
    pattern = _LONG_RUN if limit == VALUE_CHARS else re.compile(r"\S{%d,}" % (limit + 1))

    def cut(m: re.Match) -> str:
        run = m.group(0)
        end = len(run.rstrip(":,;"))  # keep the punctuation that follows the value
        return f"{run[: limit - 3]}... ({end:,} characters){run[end:]}"

    return pattern.sub(cut, text)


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


class DesignRefused(AerogsError):
    """A design folder is refused by the design-identity check (:mod:`aerogs_cli.design_check`).

    Attributes
    ----------
    reason : {"stale", "mixed", "unvalidated", "unchecked", "failed"}
        ``stale``: an artifact was made from inputs other than the files beside it;
        ``mixed``: two artifacts were made with different values of a config section
        both depend on; ``unvalidated``: no readable ``validation.h5``; ``unchecked``:
        ``validation.h5`` checked other artifacts or another config than the design's;
        ``failed``: the validation did not pass.
    folder : str
    remake : str
        The complete command that remakes the design.
    overridable : bool
        ``--allow-uncertified`` may pass it (not for a stale or mixed design: its law
        does not hold together).
    """

    def __init__(self, message: str, reason: str = "", folder: str = "", remake: str = ""):
        super().__init__(message)
        self.reason = reason
        self.folder = folder
        self.remake = remake

    def __reduce__(self):
        return (type(self), (str(self), self.reason, self.folder, self.remake))

    @property
    def overridable(self) -> bool:
        return self.reason in ("unvalidated", "unchecked", "failed")


class InconsistentDesign(DesignRefused, ArtifactError):
    """The design's artifacts are not one design (stale or mixed): never flown or exported."""

    exit_code = 2


class UncertifiedDesign(DesignRefused, ArtifactError):
    """The design has no validation, or its validation checked something else."""

    exit_code = 2


class FailedDesign(DesignRefused, CheckFailed):
    """The design's validation failed (a design check: exit 1)."""

    exit_code = 1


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
