"""The C transcription of the closed-form mu evaluator (``robust/c/mu_kernel.c``), loaded on first use.

:func:`mu_kernel` returns the loaded library, or ``None`` when it cannot be had (no C
compiler, a failed build) or when ``$AEROGS_MU_KERNEL`` is ``numpy``; callers then take the
numpy path, which is the reference: both give the same bits (``tests/test_robust.py``).
The library is built with the runtime's flags (no FMA contraction, no fast-math) and
cached under :func:`aerogs_cli.core.toolchain.cache_dir` by the SHA-256 of its source.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

__all__ = ["mu_kernel", "KERNELS"]

#: values of ``$AEROGS_MU_KERNEL`` (and of ``peak_mu(kernel=...)``)
KERNELS = ("c", "numpy")

_CDEF = """
int ag_mu_points(int n, int rows, const double *Kp, const double *Kd, const double *T, const double *gm2,
                 const double *ga2, long long n_pts, const double *w, const long long *row, int what, double *out);
int ag_mu_grid(int n, int rows, int m, const double *Kp, const double *Kd, const double *T, const double *gm2,
               const double *ga2, const double *w, double *mu, double *amax, double *work);
"""

_LOCK = threading.Lock()
_STATE: dict[str, object] = {}


def default_kernel() -> str:
    """``$AEROGS_MU_KERNEL`` (``c`` or ``numpy``), ``c`` when unset."""
    name = os.environ.get("AEROGS_MU_KERNEL", "c").strip().lower() or "c"
    return name if name in KERNELS else "c"


def mu_kernel(kernel: str | None = None):
    """``(ffi, lib)`` of the C kernel, or ``None`` for the numpy path (``kernel="numpy"``, or
    no compiler / a failed build: the numpy path is always available)."""
    kernel = default_kernel() if kernel is None else kernel
    if kernel == "numpy":
        return None
    with _LOCK:
        if "lib" not in _STATE:
            _STATE["lib"] = _load()
        return _STATE["lib"]


def _load():
    from ..core.errors import CompilerError
    from ..core.toolchain import cached_library, open_library

    try:
        import cffi

        path = cached_library("libaerogs-mu", [Path(__file__).resolve().parent / "c" / "mu_kernel.c"])
        ffi = cffi.FFI()
        ffi.cdef(_CDEF)
        return ffi, open_library(ffi, path)
    except (CompilerError, OSError, ImportError):
        return None
