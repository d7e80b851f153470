"""Write a folder of files atomically: all the new files, or the old folder untouched.

The files are written into a temporary sibling folder (same file system), flushed, and
the folder is renamed into place; an existing folder is first renamed aside and removed
only once the new one is in place.  A failure at any point removes the temporary folder
and leaves the previous folder as it was.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable

from ..core.errors import StorageError, os_error_message

__all__ = ["write_folder"]


def write_folder(folder: str | Path, files: dict[str, Callable[[], str]]) -> list[Path]:
    """Replace ``folder`` as a whole by one holding ``files`` (name -> function giving the text).

    The texts are produced while the temporary folder is written, so an error while
    making one (or a full disk while writing it) leaves ``folder`` as it was.

    Returns
    -------
    list of Path
        The files, under their final names.

    Raises
    ------
    StorageError
        The folder cannot be made, written or renamed (a full disk, a read-only
        folder): the message names the file; nothing is left behind.
    """
    folder = Path(os.path.abspath(folder))
    parent = folder.parent
    current = folder
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:
        raise StorageError(os_error_message(exc, "create the folder", folder)) from None
    aside = None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes 0700; an export is an ordinary folder
        for name, make in files.items():
            current = folder / name
            with open(tmp / name, "w", encoding="utf-8") as fh:
                fh.write(make())
                fh.flush()
                os.fsync(fh.fileno())
        current = folder
        if folder.exists():
            aside = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".old", dir=parent))
            os.rmdir(aside)
            os.rename(folder, aside)
        try:
            os.rename(tmp, folder)
        except BaseException:
            if aside is not None:
                os.rename(aside, folder)
                aside = None
            raise
    except OSError as exc:  # a full disk, mostly: named by the file it was writing
        shutil.rmtree(tmp, ignore_errors=True)
        raise StorageError(os_error_message(exc, "write", current)) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)
    return [folder / name for name in files]
