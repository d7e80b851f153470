"""The target check: the Cortex-M7 build against the x86 build of the same export, per state.

:func:`check_target` steps a cross-compiled export (:mod:`.target`) in the emulator
(:mod:`.emulator`) and the x86 build of the same sources (the host compiler, the same
harness) on the same states, and reports the instructions of each step (and of its
lookup), the stack, the flash and RAM, and the largest command difference.

Tolerances (commands: rotor thrusts and joint torques, relative to the larger of 1 N
and the largest command of the state):

* double: 1e-12 (both builds round the same operations; only the libm's sin/cos may
  differ in the last bit, newlib's fdlibm against glibc);
* float: 1e-5, about 170 float ulps at 1 N: newlib's and glibc's ``sinf``/``cosf`` may
  differ by an ulp, which the blend (about 70 products of gains up to 10^3) carries to
  the commands.  The clusters blended must be the same in both precisions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.errors import CheckFailed
from ..core.toolchain import cache_dir, compile_shared
from .emulator import Emulator
from .target import TargetBuild, harness_source

__all__ = ["TOLERANCE", "HostBuild", "TargetRun", "run_states", "flight_states", "random_states", "check_target"]

#: Largest command difference (relative, see the module docstring) target vs x86.
TOLERANCE = {"double": 1e-12, "float": 1e-5}


class HostBuild:
    """The x86 (host compiler) build of an export with the target's harness.

    Parameters
    ----------
    export_folder : Path
    precision : {"float", "double"}
    k : int
        Clusters blended.
    """

    def __init__(self, export_folder: Path, precision: str, k: int, defines: tuple = (), *, n_outputs: int | None = None):
        import hashlib

        import cffi

        export_folder = Path(export_folder)
        src = harness_source()
        h = hashlib.sha256(src.encode() + (export_folder / "aerogs.c").read_bytes() + repr((precision, defines)).encode())
        h.update((export_folder / "aerogs.h").read_bytes())
        out = cache_dir() / "target-host" / f"libaerogs-target-{precision}-{h.hexdigest()[:20]}.so"
        if not out.exists():
            harness = out.with_suffix(".c")
            harness.parent.mkdir(parents=True, exist_ok=True)
            harness.write_text(src)
            flags = ("-I", str(export_folder)) + (("-DAEROGS_FLOAT",) if precision == "float" else ())
            flags += tuple(f"-D{m}" for m in defines)
            compile_shared([harness, export_folder / "aerogs.c"], out, flags)
        real = "float" if precision == "float" else "double"
        ffi = cffi.FFI()
        ffi.cdef(f"""void ag_target_reset(void); void ag_target_step(void);
                     {real} *ag_target_inputs(void); {real} *ag_target_commands(void);
                     int *ag_target_clusters(void); long *ag_target_diagnostics(void);""")
        self.lib = ffi.dlopen(str(out))
        self.ffi, self.k, self.dtype = ffi, k, (np.float32 if precision == "float" else np.float64)
        self.n_outputs = 12 + k if n_outputs is None else int(n_outputs)

    def reset(self) -> None:
        self.lib.ag_target_reset()

    def step(self, inputs) -> tuple[np.ndarray, np.ndarray]:
        """(commands (r + 2n - 4 + k,), clusters (k,)) of one step on ``inputs`` (5n + 4,)."""
        buf = self.lib.ag_target_inputs()
        for i, v in enumerate(np.asarray(inputs, self.dtype).reshape(-1)):
            buf[i] = float(v)
        self.lib.ag_target_step()
        cmd, cl = self.lib.ag_target_commands(), self.lib.ag_target_clusters()
        return np.array([cmd[i] for i in range(self.n_outputs)], float), np.array([cl[i] for i in range(self.k)])


@dataclass(frozen=True)
class TargetRun:
    """One law stepped on the target over a set of states.

    Attributes
    ----------
    precision : str
    mode : {"sequence", "reset"}
        One vehicle state carried through the states in order, or a reset before each.
    instructions, lookup, stack, visited : ndarray of int, shape (n,)
        Per step: instructions in ``aerogs_step``, of which in ``aerogs_lookup``, stack
        bytes, samples the lookup visited.
    max_error : float
        Largest relative command difference target vs x86 (nan: not compared).
    cluster_mismatches : int
        Steps whose blended clusters differ from x86's.
    build : TargetBuild
    """

    precision: str
    mode: str
    instructions: np.ndarray
    lookup: np.ndarray
    stack: np.ndarray
    visited: np.ndarray
    max_error: float
    cluster_mismatches: int
    build: TargetBuild = field(repr=False)

    def stats(self, what: str = "instructions") -> tuple[int, int, int]:
        """(median, p99, max) of a per-step array."""
        a = getattr(self, what)
        return int(np.median(a)), int(np.percentile(a, 99)), int(np.max(a))

    @property
    def within_tolerance(self) -> bool:
        return self.cluster_mismatches == 0 and not self.max_error > TOLERANCE[self.precision]


def _command_error(a: np.ndarray, b: np.ndarray, m: int = 6) -> float:
    """Largest difference of the first ``m`` outputs (thrusts and joint torques), relative."""
    return float(np.max(np.abs(a[:m] - b[:m])) / max(1.0, float(np.max(np.abs(b[:m])))))


def run_states(build: TargetBuild, states: np.ndarray, *, mode: str = "sequence", host: HostBuild | None = None,
               progress=None) -> TargetRun:  # fmt: skip
    """Step ``build`` in the emulator on every row of ``states`` (m, 5n + 4).

    Parameters
    ----------
    build : TargetBuild
    states : ndarray, shape (m, 5n + 4)
        q, qd_measured, q_des, qd_des, qdd_des, payload per row (:func:`flight_states`).
    mode : {"sequence", "reset"}
    host : HostBuild, optional
        The x86 build to compare every step with.
    progress : callable, optional
        Called with the number of steps done, every 500 steps.
    """
    if mode not in ("sequence", "reset"):
        raise ValueError(f"unknown mode {mode!r}")
    states = np.asarray(states, float).reshape(-1, build.n_inputs)
    emu = Emulator(build)
    emu.reset()
    if host is not None:
        host.reset()
    n = len(states)
    ins, lk, stk, vis = (np.zeros(n, np.int64) for _ in range(4))
    err, mism = (0.0 if host is not None else float("nan")), 0
    for i, x in enumerate(states):
        if mode == "reset" and i:
            emu.reset()
            if host is not None:
                host.reset()
        s = emu.step(x)
        ins[i], lk[i], stk[i], vis[i] = s.instructions, s.lookup, s.stack, s.visited
        if host is not None:
            cmd, cl = host.step(x)
            if not np.array_equal(cl, s.clusters):
                mism += 1
            else:
                err = max(err, _command_error(s.commands, cmd, build.n_commands))
        if progress is not None and (i + 1) % 500 == 0:
            progress(i + 1)
    return TargetRun(build.precision, mode, ins, lk, stk, vis, err, mism, build)


def flight_states(cfg, simulation, every: int = 1) -> np.ndarray:
    """Every ``every``-th state of a simulation artifact as step inputs (m, 5n + 4).

    The measured state as logged (q, qd), the reference (qdd_des from the scenario) and
    the declared payload.
    """
    from ..airframe import airframe
    from ..simulation import reference

    t = np.asarray(simulation["t"], float)
    qdd = reference(cfg.scenario, t, tuple(airframe(cfg).names[4:]))[2]  # the airframe's arm joints
    cols = [simulation["q"], simulation["qd"], simulation["q_des"], simulation["qd_des"], qdd,
            simulation["payload_declared"]]  # fmt: skip
    x = np.column_stack([np.asarray(c, float) for c in cols])
    return x[:: max(1, int(every))]


def random_states(envelope, n: int, seed: int = 0) -> np.ndarray:
    """``n`` states drawn over the envelope (off-grid payloads), with a reference near
    each (q_des within 0.05 of q, the rates as reference, no acceleration), (n, 34)."""
    from ..design.sampling import envelope_states

    s = envelope_states(envelope, n, seed)
    rng = np.random.default_rng([int(seed), 1])
    q_des = s.q + rng.uniform(-0.05, 0.05, size=s.q.shape)
    return np.column_stack([s.q, s.qd, q_des, s.qd, np.zeros_like(s.q), s.payload])


def check_target(build: TargetBuild, export_folder: Path, states: np.ndarray, *, mode: str = "sequence",
                 progress=None) -> TargetRun:  # fmt: skip
    """:func:`run_states` against the x86 build of ``export_folder``.

    Raises
    ------
    CheckFailed
        The target's commands differ from x86's beyond :data:`TOLERANCE`, or other clusters.
    """
    host = HostBuild(export_folder, build.precision, build.k, build.defines, n_outputs=build.n_outputs)
    run = run_states(build, states, mode=mode, host=host, progress=progress)
    if not run.within_tolerance:
        raise CheckFailed(
            f"the Cortex-M7 {build.precision} build differs from x86: largest relative command difference "
            f"{run.max_error:.3g} (tolerance {TOLERANCE[build.precision]:g}), {run.cluster_mismatches} steps "
            "with other clusters"
        )
    return run


@dataclass(frozen=True)
class TargetReport:
    """``aerogs export --target``: the export, its two target builds and their checks.

    Attributes
    ----------
    export : ExportResult
    runs : dict
        ``precision -> TargetRun`` (float, double).
    states : str
        Which states were stepped (for the summary).
    """

    export: object
    runs: dict
    states: str


def export_target(design, out: Path | None = None, *, controller: str = "scheduled", every: int = 10,
                  n_random: int = 2000, progress=None) -> TargetReport:  # fmt: skip
    """Export a design, cross-compile it for the Cortex-M7 in float and double, and check both
    in the emulator against x86.

    Parameters
    ----------
    design : Design
        From :func:`aerogs_cli.design.load_design`.
    out : Path, optional
        The export folder (:func:`.export.export_design`); the builds go to ``out/cortex-m7/``.

    The states: every ``every``-th state of the design's ``simulation.h5`` when the folder
    has one (one vehicle state carried through), else ``n_random`` states drawn over the
    envelope, each from a reset state.

    Raises
    ------
    CompilerError
        No cross toolchain or no emulator (one line naming what to install).
    CheckFailed
        A target build's commands differ from x86's (:data:`TOLERANCE`).
    """
    from ..artifacts import FILENAMES, read_artifact
    from ..core.errors import CompilerError
    from .emulator import emulator_available
    from .export import ACK_MACRO, export_design
    from .target import TARGET, build_target, cross_compiler

    cross_compiler()
    why = emulator_available()
    if why:
        raise CompilerError(f"no Cortex-M7 emulator: {why}")
    cfg = design.config
    res = export_design(design, out, controller=controller)
    folder = Path(res.folder)
    sim_path = Path(design.folder) / FILENAMES["simulate"]
    if sim_path.exists():
        sim = read_artifact(sim_path, "simulate")
        states, mode = flight_states(cfg, sim, every), "sequence"
        what = f"every {every}th state of {sim_path.name} ({len(states)} steps, in order)"
    else:
        states, mode = random_states(cfg.envelope, n_random, 0), "reset"
        what = f"{n_random} random envelope states, each from a reset state"
    runs = {}
    for precision in ("float", "double"):
        ack = (ACK_MACRO,) if design.uncertified else ()
        build = build_target(folder, folder / TARGET, precision, defines=ack)
        runs[precision] = check_target(build, folder, states, mode=mode, progress=progress)
    return TargetReport(res, runs, what)
