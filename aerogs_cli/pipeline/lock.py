"""The artifacts folder: where it is, how it is made, and its lock (one writer at a time)."""

from __future__ import annotations

import fcntl
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from ..core.errors import LockError, StorageError, os_error_message

__all__ = ["default_artifacts_dir", "LOCK_NAME", "make_folder", "artifacts_lock", "lock_holder"]


def default_artifacts_dir(config_path: str | Path) -> Path:
    """``artifacts/<config file stem>/``, relative to the working directory."""
    return Path("artifacts") / Path(config_path).stem


LOCK_NAME = ".aerogs.lock"
_HELD: dict[Path, int] = {}  # folders this process holds the lock of -> lock file descriptor


def make_folder(folder: Path) -> None:
    """Create an artifacts folder (and parents), as a :class:`StorageError` on failure."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "create the artifacts folder", folder)) from None
    try:  # a real write says why (read-only, immutable, ...), where os.access may not
        fd, probe = tempfile.mkstemp(prefix=".aerogs-probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "write into", folder)) from None


def _check_replaceable(paths) -> None:
    """Refuse before work when an existing output cannot be replaced (immutable, append-only)."""
    for path in paths:
        if path.exists() and not os.access(path, os.W_OK):
            try:
                with open(path, "r+b"):
                    pass
            except OSError as exc:
                raise StorageError(os_error_message(exc, "replace", path)) from None


@contextmanager
def artifacts_lock(folder: Path, option: str = "--artifacts") -> Iterator[None]:
    """Hold an exclusive lock on an artifacts folder, or refuse at once.

    The lock file holds ``"<pid> <stage>"``, so that ``status`` can say who runs what.
    ``option`` is the command-line option that names the folder, for the message
    (``--out`` for a mission's folder).

    Raises
    ------
    LockError
        Another process holds the lock.
    StorageError
        The folder or its lock file cannot be created or written.
    """
    folder = Path(folder)
    created = not folder.exists()
    make_folder(folder)
    lock_path = folder / LOCK_NAME
    try:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "write into", folder)) from None
    key = folder.resolve()
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").split()
            pid = holder[0] if holder else "unknown"
            raise LockError(
                f"{folder} is in use by another aerogs process (pid {pid}); wait for it or give another folder with {option}"
            ) from None
        _write_lock(fd, lock_path, str(os.getpid()))
        _HELD[key] = fd
        yield
    finally:
        _HELD.pop(key, None)
        os.close(fd)
        if created and [p.name for p in folder.iterdir()] == [LOCK_NAME]:
            lock_path.unlink(missing_ok=True)  # a folder this call made, and nothing came of it
            folder.rmdir()


def _write_lock(fd: int, lock_path: Path, text: str) -> None:
    """Write ``"<pid> [<stage>]"`` into the lock file; a full disk is refused here, naming
    it, before any work (nothing could be written after the work either)."""
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, text.encode(), 0)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "write", lock_path)) from None


def _note_lock(folder: Path, stage: str) -> None:
    """Record in the held lock file which stage runs now."""
    fd = _HELD.get(Path(folder).resolve())
    if fd is not None:
        _write_lock(fd, Path(folder) / LOCK_NAME, f"{os.getpid()} {stage}")


def lock_holder(folder: str | Path) -> tuple[int, str] | None:
    """``(pid, stage)`` of the process running in ``folder``, or None when it is idle.

    Never creates anything: a folder without a lock file is idle.
    """
    path = Path(folder) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            words = os.pread(fd, 128, 0).decode(errors="replace").split()
            pid = int(words[0]) if words and words[0].isdigit() else -1
            return pid, (words[1] if len(words) > 1 else "")
        except OSError:
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)
