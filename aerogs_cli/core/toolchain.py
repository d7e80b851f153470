"""The system C compiler and the cache of what it built.

Both C libraries of aerogs (the closed-form mu kernel of :mod:`aerogs_cli.robust` and the
flight runtime of :mod:`aerogs_cli.flight`) are compiled with the same flags by
:func:`compile_shared` and kept under :func:`cache_dir` by the SHA-256 of their sources,
the flags and the compiler.  A source's ``#include "..."`` resolves next to the source.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

from .errors import CompilerError

__all__ = ["CFLAGS", "cache_dir", "compiler", "compile_shared"]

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


def compiler() -> list[str]:
    """The C compiler command (``$CC``, default ``cc``), checked to exist.

    Raises
    ------
    CompilerError
        No such compiler on ``PATH``.
    """
    cmd = shlex.split(os.environ.get("CC") or "cc")
    if not cmd or shutil.which(cmd[0]) is None:
        name = cmd[0] if cmd else ""
        raise CompilerError(
            f"no C compiler: {name!r} not found (install gcc or clang, set CC, "
            "or use the Python engine: [simulate] engine = \"python\")"
        )
    return cmd


def compile_shared(sources: list[Path], out: Path, flags: tuple[str, ...] = ()) -> None:
    """Compile C sources into the shared library ``out`` (atomically: temp file, rename).

    Raises
    ------
    CompilerError
        No compiler, or it failed (the message holds its first error line).
    """
    cc = compiler()
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=out.name + ".", suffix=".tmp", dir=out.parent)
    os.close(fd)
    cmd = [*cc, *CFLAGS, *flags, "-o", tmp, *map(str, sources), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr.strip()[:200])
            raise CompilerError(f"C compiler {cc[0]!r} failed building {out.name}: {first}")
        os.replace(tmp, out)
    except OSError as exc:
        raise CompilerError(f"C compiler {cc[0]!r} could not run: {exc}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
