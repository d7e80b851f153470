"""Build and load the C runtime library (the flight law plus the closed loop).

The sources in ``aerogs_cli/flight/c/`` are compiled once per precision with the system
C compiler (``$CC``, default ``cc``) into a shared library, cached under
``$AEROGS_CACHE`` (default ``~/.cache/aerogs``) by the SHA-256 of the sources, the flags
and the compiler; later runs load the cached file.  The library is loaded with cffi in
ABI mode (``ffi.dlopen``): no Python headers are needed, and every call releases the
GIL, so scenarios run in parallel threads.

The design tables are not compiled in: they are passed at run time as a struct of
pointers (:mod:`.tables`), so one build serves every design of one size: the degrees of
freedom ``n`` are a compile-time constant (``-DAEROGS_N``), one build per precision and n.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from pathlib import Path

from ..core.errors import CompilerError
from ..core.toolchain import cache_dir, cached_library, open_library

__all__ = ["C_DIR", "SOURCES", "Runtime", "load_runtime"]

C_DIR = Path(__file__).resolve().parent / "c"
#: Every file the runtime library is built from (the content hash covers them all).
SOURCES = ("aerogs.h", "aerogs_math.h", "aerogs_law.c", "dynamics.inc", "lookup_bounded.inc", "lookup_tree.inc", "aerogs_rbd.h", "aerogs_rbd.c",
           "runtime.c")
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
    REAL alloc[32];
    REAL alloc_inv[32];
    REAL thrust_min, thrust_max, joint_torque_max;
    int saturation;
    REAL alpha;
    int n_joint_factors;
    const REAL *slice_radius2;
    int n_slices;
    const int *slice_member_start;
    const REAL *slice_values;
    const REAL *slice_box;
    const int *slice_stride;
    const short *slice_labels;
    int n_rotors;
    int law;
    REAL ct_kp, ct_kd;
    const REAL *joint_torque_limits;
    const REAL *blend_cap;
    int n_tree_nodes;
    const int *tree_node;
    const REAL *tree_box;
    const aerogs_model *model;
} aerogs_design;

size_t ag_state_size(void);
size_t ag_real_size(void);
int ag_dof(void);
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
void ag_integrate_design(const aerogs_design *d, const REAL payload[4], REAL x[6], REAL v[6], const REAL u[6],
                         const REAL dist[6], REAL h, int steps);
double ag_bench_rbd(const aerogs_model *m, const REAL p12[12], int what, int n, int reps, int nv, const REAL *q,
                    const REAL *qd, const REAL *tau, const REAL *payload, double *checksum);
double ag_bench(const aerogs_design *d, void *st, int what, int n, int reps, const REAL *q, const REAL *qd,
                const REAL *q_des, const REAL *qd_des, const REAL *qdd_des, const REAL *payload, REAL ct_kp,
                REAL ct_kd, REAL h, double *checksum);
"""

_RBD_CDEF = """
typedef struct {
    int n;
    const int *parent;
    const int *kind;
    const int *q_index;
    const REAL *axis;
    const REAL *rotation;
    const REAL *translation;
    const REAL *mass;
    const REAL *com;
    const REAL *inertia;
    const int *flags;
    REAL gravity[3];
    int payload_joint;
    REAL payload_rotation[9];
    REAL payload_translation[3];
} aerogs_model;

int aerogs_rnea(const aerogs_model *m, const REAL payload[4], const REAL q[], const REAL qd[], const REAL qdd[],
                REAL tau[]);
int aerogs_bias(const aerogs_model *m, const REAL payload[4], const REAL q[], const REAL qd[], REAL N[]);
int aerogs_gravity(const aerogs_model *m, const REAL payload[4], const REAL q[], REAL G[]);
int aerogs_crba(const aerogs_model *m, const REAL payload[4], const REAL q[], REAL M[]);
int aerogs_aba(const aerogs_model *m, const REAL payload[4], const REAL q[], const REAL qd[], const REAL tau[],
               REAL qdd[]);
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
    n : int
        Degrees of freedom of the states it steps (``AEROGS_N``).
    """

    ffi: object
    lib: object
    precision: str
    path: Path
    state_size: int
    n: int = 6

    @property
    def real(self) -> str:
        return "double" if self.precision == "double" else "float"


def load_runtime(precision: str = "double", *, heap_max: int | None = None, n: int = 6) -> Runtime:
    """The runtime library for ``precision`` ("double" or "float") and ``n`` degrees of
    freedom (4 base coordinates and n - 4 >= 1 arm joints), built on first use.

    ``heap_max`` overrides the frontier capacity of the samples lookup (tests use a tiny
    one to exercise the exhaustive scan).

    Raises
    ------
    CompilerError
        The library is not cached and cannot be built.
    """
    if precision not in ("double", "float"):
        raise ValueError(f"unknown precision {precision!r}")
    if not 5 <= int(n) <= 64:
        raise ValueError(f"the runtime steps 5 to 64 degrees of freedom, not {n}")
    import cffi

    flags = ("-DAEROGS_FLOAT",) if precision == "float" else ()
    if heap_max is not None:
        flags += (f"-DAEROGS_HEAP_MAX={int(heap_max)}",)
    if int(n) != 6:
        flags += (f"-DAEROGS_N={int(n)}", f"-DAEROGS_NV_MAX={max(12, int(n))}")
    key = (precision, flags, os.environ.get("CC") or "cc", str(cache_dir()))
    with _LOCK:
        if key in _LOADED:
            return _LOADED[key]
        path = cached_library(f"libaerogs-{precision}" + ("" if int(n) == 6 else f"-n{int(n)}"), [C_DIR / n for n in SOURCES], flags, build=[C_DIR / "runtime.c"])
        ffi = cffi.FFI()
        real = "double" if precision == "double" else "float"
        ffi.cdef((_RBD_CDEF + _DESIGN_CDEF).replace("REAL", real) + (_SIM_CDEF if precision == "double" else ""))
        lib = open_library(ffi, path)
        if lib.ag_real_size() != ffi.sizeof(real) or lib.ag_dof() != int(n):
            raise CompilerError(f"{path} was built for another precision or size; delete it and retry")
        rt = Runtime(ffi, lib, precision, path, int(lib.ag_state_size()), int(n))
        _LOADED[key] = rt
        return rt

