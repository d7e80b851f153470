"""The system C compiler and the cache of what it built.

Both C libraries of aerogs (the closed-form mu kernel of :mod:`aerogs_cli.robust` and the
flight runtime of :mod:`aerogs_cli.flight`) are compiled with the same flags by
:func:`compile_shared` and kept under :func:`cache_dir` by the SHA-256 of their sources
and flags and that of the compiler (a host without a compiler uses what the cache holds).
Every cache error names the cache folder and ``AEROGS_CACHE``.  A source's ``#include "..."`` resolves next to the source.
"""

from __future__ import annotations

import errno
import hashlib
import os
import re
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

from .errors import CompilerError

__all__ = ["CFLAGS", "CACHE_HINT", "cache_dir", "compiler", "compile_shared", "cached_library", "open_library"]

#: Flags of every build: no value-changing optimisation (results must equal the Python
#: law to rounding), no fused multiply-add contraction.
CFLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra")


def cache_dir() -> Path:
    """Where built libraries are kept: ``$AEROGS_CACHE`` or ``~/.cache/aerogs``."""
    env = os.environ.get("AEROGS_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "aerogs"


#: Where the cache can be moved, for every cache message.
CACHE_HINT = "set AEROGS_CACHE to another folder"


def _no_compiler_text(name: str) -> str:
    return (f"no C compiler: {name!r} not found (install gcc or clang, set CC, "
            "or use the Python engine: [simulate] engine = \"python\")")  # fmt: skip


def compiler(required: bool = True) -> list[str] | None:
    """The C compiler command (``$CC``, default ``cc``), checked to exist.

    Parameters
    ----------
    required : bool
        Raise when there is none (else return None).

    Raises
    ------
    CompilerError
        No such compiler on ``PATH`` (and ``required``).
    """
    cmd = shlex.split(os.environ.get("CC") or "cc")
    if not cmd or shutil.which(cmd[0]) is None:
        if not required:
            return None
        raise CompilerError(_no_compiler_text(cmd[0] if cmd else ""))
    return cmd


def _cache_error(exc: OSError, folder: Path) -> CompilerError:
    from .errors import os_error_message

    return CompilerError(f"{os_error_message(exc, 'write the compiled-library cache', folder)} ({CACHE_HINT})")


def _first_error(stderr: str, returncode: int) -> str:
    """The compiler's own first error line (a linker's "final link failed: ..." before
    collect2's "ld returned 1"), else its first line, else its exit status."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    marked = [ln for ln in lines if re.search(r"error: |failed: |undefined reference|cannot find ", ln)]
    own = [ln for ln in marked if not ln.startswith("collect2")]
    line = (own or marked or lines or [""])[0]
    return line[:300] if line else f"it exited with status {returncode} without a message"


def compile_shared(sources: list[Path], out: Path, flags: tuple[str, ...] = ()) -> None:
    """Compile C sources into the shared library ``out`` (atomically: temp file, rename).

    Raises
    ------
    CompilerError
        No compiler, a cache folder that cannot be written (full, read-only: the
        message names it and ``AEROGS_CACHE``), or the compiler failed (the message holds
        its own first error line).
    """
    cc = compiler()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=out.name + ".", suffix=".tmp", dir=out.parent)
        os.close(fd)
    except OSError as exc:
        raise _cache_error(exc, out.parent) from None
    cmd = [*cc, *CFLAGS, *flags, "-o", tmp, *map(str, sources), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            if "no space left on device" in proc.stderr.lower():
                raise _cache_error(OSError(errno.ENOSPC, "No space left on device"), out.parent)
            raise CompilerError(f"C compiler {cc[0]!r} failed building {out.name} in the cache {out.parent} "
                                f"(AEROGS_CACHE): {_first_error(proc.stderr, proc.returncode)}")  # fmt: skip
        os.replace(tmp, out)
    except OSError as exc:
        raise CompilerError(f"C compiler {cc[0]!r} could not run: {exc}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(part if isinstance(part, bytes) else repr(part).encode())
    return h.hexdigest()[:20]


def cached_library(stem: str, sources: list[Path], flags: tuple[str, ...] = (), *, build: list[Path] | None = None) -> Path:
    """The cached shared library built from ``sources`` with ``flags``, built first if needed.

    The file is named by two hashes, of the sources and flags and of the compiler
    command: ``<stem>-<sources>-<compiler>.so``.  With a compiler, its own build is used
    (or made); without one, a library built from the same sources and flags by any
    compiler is used, so that a host without a compiler runs what the cache holds.

    Parameters
    ----------
    stem : str
    sources : list of Path
        Every file the library depends on (hashed).
    flags : tuple of str
    build : list of Path, optional
        The files given to the compiler (default ``sources``).

    Raises
    ------
    CompilerError
        No compiler and nothing suitable in the cache, the cache cannot be written, or
        the build failed.
    """
    src = _digest(*(p.name.encode() + b"\0" + p.read_bytes() for p in sources), CFLAGS, flags)
    folder = cache_dir()
    cc = compiler(required=False)
    if cc is None:
        found = sorted(folder.glob(f"{stem}-{src}-*.so"), key=lambda p: p.stat().st_mtime, reverse=True)
        if found:
            return found[0]
        name = shlex.split(os.environ.get("CC") or "cc")
        raise CompilerError(_no_compiler_text(name[0] if name else "")[:-1]
                            + f"; the cache {folder} (AEROGS_CACHE) holds no build of these sources)")  # fmt: skip
    path = folder / f"{stem}-{src}-{_digest(cc)}.so"
    if not path.exists():
        compile_shared(build if build is not None else sources, path, flags)
    return path


def _truncated_elf(path: Path) -> bool:
    """A 64-bit ELF file shorter than its own section table says (the loader would map
    pages past its end and die of SIGBUS instead of reporting an error)."""
    import struct

    with open(path, "rb") as f:
        head = f.read(64)
        size = os.fstat(f.fileno()).st_size
    if len(head) < 64 or head[:4] != b"\x7fELF" or head[4] != 2:
        return len(head) < 64 and head[:4] == b"\x7fELF"
    order = "<" if head[5] == 1 else ">"
    shoff, = struct.unpack_from(order + "Q", head, 0x28)
    shentsize, shnum = struct.unpack_from(order + "HH", head, 0x3A)
    return shoff + shentsize * shnum > size


def open_library(ffi, path: Path):
    """``ffi.dlopen(path)``; a damaged file is a CompilerError naming it and the cache."""
    try:
        if _truncated_elf(path):
            raise OSError(f"{path.name} is truncated")
        return ffi.dlopen(str(path))
    except OSError as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CompilerError(f"cannot load the cached library {path} ({reason}): delete it, or {CACHE_HINT}") from None
