"""Build and load the C runtime library (the flight law plus the closed loop).

The sources in ``aerogs_cli/flight/c/`` are compiled once per precision with the system
C compiler (``$CC``, default ``cc``) into a shared library, cached under
``$AEROGS_CACHE`` (default ``~/.cache/aerogs``) by the SHA-256 of the sources, the flags
and the compiler; later runs load the cached file.  The library is loaded with cffi in
ABI mode (``ffi.dlopen``): no Python headers are needed, and every call releases the
GIL, so scenarios run in parallel threads.

The design tables are not compiled in: they are passed at run time as a struct of
pointers (:mod:`.tables`), so one build serves every design.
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
import threading
from dataclasses import dataclass
from pathlib import Path

from ..core.errors import CompilerError

__all__ = ["C_DIR", "SOURCES", "Runtime", "load_runtime", "cache_dir", "compiler", "compile_shared", "cached_library",
           "open_library"]

C_DIR = Path(__file__).resolve().parent / "c"
#: Every file the runtime library is built from (the content hash covers them all).
SOURCES = ("aerogs.h", "aerogs_law.c", "dynamics.inc", "runtime.c")
#: Flags of every build: no value-changing optimisation (results must equal the Python
#: law to rounding), no fused multiply-add contraction.
CFLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", "-Wextra")

_DESIGN_CDEF = """
typedef struct {
    int n_clusters;
    int k;
    int gravity_online;
    const REAL *M_hat;
    const REAL *N_hat;
    const REAL *Kp;
    const REAL *Kd;
    int packed;
    REAL eps;
    int n_key;
    const int *key_source;
    const REAL *key_low;
    const REAL *key_span;
    const REAL *key_weight;
    int lookup;
    const REAL *centroids;
    int n_groups;
    const int *group_size;
    const int *group_dims;
    const int *group_offset;
    const int *group_stride;
    const int *key_group;
    const int *key_column;
    const REAL *group_values;
    const unsigned char *labels;
    int label_bits;
    REAL params[16];
    REAL alloc[16];
    REAL alloc_inv[16];
    REAL thrust_min, thrust_max, joint_torque_max;
    int saturation;
    REAL alpha;
} aerogs_design;

size_t ag_state_size(void);
size_t ag_real_size(void);
void ag_state_diagnostics(const void *st, long out[3]);
void aerogs_reset(void *state);
void ag_step_rows(const aerogs_design *d, void *states, int n, const REAL *q, const REAL *qd,
                  const REAL *q_des, const REAL *qd_des, const REAL *qdd_des, const REAL *payload,
                  int law_only, REAL *thrust, REAL *u, REAL *Q, long long *cluster, REAL *weight,
                  unsigned char *saturated);
void ag_computed_torque(const REAL params[12], REAL kp, REAL kd, const REAL q[6], const REAL qd[6],
                        const REAL q_des[6], const REAL qd_des[6], const REAL qdd_des[6],
                        const REAL payload[4], REAL Q[6]);
void ag_integrate(const REAL p[16], REAL x[6], REAL v[6], const REAL u[6], const REAL dist[6],
                  REAL h, int steps);
double ag_bench(const aerogs_design *d, void *st, int what, int n, int reps, const REAL *q, const REAL *qd,
                const REAL *q_des, const REAL *qd_des, const REAL *qdd_des, const REAL *payload, REAL ct_kp,
                REAL ct_kd, REAL h, double *checksum);
"""

_SIM_CDEF = """
typedef struct {
    int n_steps;
    int substeps;
    double h;
    int delay_steps;
    double divergence_error;
    int law;
    double ct_kp, ct_kd;
    int k_log;
} ag_sim_config;

int ag_simulate(const aerogs_design *d, void *st, const ag_sim_config *c,
                const double *q0, const double *qd0, const double *q_des, const double *qd_des,
                const double *qdd_des, const double *pay_true, const double *pay_decl,
                const double *dist, const double *noise_q, const double *noise_qd,
                double *log_q, double *log_qd, double *log_u, double *log_Q, double *log_thrust,
                long long *log_nb, double *log_w, unsigned char *log_sat, double *log_ct,
                double *x_end, int *failed);
"""

_LOCK = threading.Lock()
_LOADED: dict[tuple[str, str], "Runtime"] = {}


@dataclass(frozen=True)
class Runtime:
    """A loaded runtime library.

    Attributes
    ----------
    ffi : cffi.FFI
    lib : cffi library object
        ``aerogs_reset``, ``ag_step_rows``, ``ag_computed_torque``, ``ag_integrate`` and
        (double only) ``ag_simulate``.
    precision : {"double", "float"}
    path : Path
        The cached shared library.
    state_size : int
        Bytes of one ``aerogs_state``.
    """

    ffi: object
    lib: object
    precision: str
    path: Path
    state_size: int

    @property
    def real(self) -> str:
        return "double" if self.precision == "double" else "float"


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
    from ..core.errors import os_error_message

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
    cmd = [*cc, *CFLAGS, *flags, "-I", str(C_DIR), "-o", tmp, *map(str, sources), "-lm"]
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


def load_runtime(precision: str = "double", *, heap_max: int | None = None) -> Runtime:
    """The runtime library for ``precision`` ("double" or "float"), built on first use.

    ``heap_max`` overrides the frontier capacity of the samples lookup (tests use a tiny
    one to exercise the exhaustive scan).

    Raises
    ------
    CompilerError
        The library is not cached and cannot be built.
    """
    if precision not in ("double", "float"):
        raise ValueError(f"unknown precision {precision!r}")
    import cffi

    flags = ("-DAEROGS_FLOAT",) if precision == "float" else ()
    if heap_max is not None:
        flags += (f"-DAEROGS_HEAP_MAX={int(heap_max)}",)
    key = (precision, flags, os.environ.get("CC") or "cc", str(cache_dir()))
    with _LOCK:
        if key in _LOADED:
            return _LOADED[key]
        path = cached_library(f"libaerogs-{precision}", [C_DIR / n for n in SOURCES], flags, build=[C_DIR / "runtime.c"])
        ffi = cffi.FFI()
        real = "double" if precision == "double" else "float"
        ffi.cdef(_DESIGN_CDEF.replace("REAL", real) + (_SIM_CDEF if precision == "double" else ""))
        lib = open_library(ffi, path)
        if lib.ag_real_size() != ffi.sizeof(real):
            raise CompilerError(f"{path} was built for another precision; delete it and retry")
        rt = Runtime(ffi, lib, precision, path, int(lib.ag_state_size()))
        _LOADED[key] = rt
        return rt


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
