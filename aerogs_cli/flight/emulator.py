"""Run a Cortex-M7 build of the law in an emulator and count its instructions.

The ELF of :func:`.target.build_target` is loaded section by section (pyelftools) into
a unicorn Arm emulator with the Cortex-M7 CPU model in plain Thumb mode (unicorn 2.1.4
ignores the model under ``UC_MODE_MCLASS`` and rejects double-precision FP there), with
the FPU enabled through CPACR.  Each call starts at a harness entry point with the
stack pointer at the top of RAM and returns to a trampoline where emulation stops.

Counting: a basic-block hook adds the instructions of every block executed (Thumb-2
lengths decoded from the code: a halfword whose top five bits are 11101, 11110 or 11111
starts a 32-bit instruction).  That is the architectural count (what the core's PMU
counts as instructions executed): instructions of an IT block whose condition fails
are included; a per-instruction hook skips those (about 0.3% fewer on the law).
Instructions are counted inside ``aerogs_step`` (the harness' copies excluded) and,
of those, inside ``aerogs_lookup``, from the block at each function's entry to the
block at its return address.

Stack: before each call the stack region is painted with a byte pattern; after it, the
lowest overwritten byte gives the depth reached below the stack pointer at
``aerogs_step``'s entry.
"""

from __future__ import annotations

import bisect
import struct
from dataclasses import dataclass

import numpy as np

from ..core.errors import CompilerError, InternalError
from .target import FLASH_BASE, FLASH_SIZE, RAM_BASE, RAM_SIZE, TargetBuild

__all__ = ["Emulator", "StepCount", "emulator_available", "N_INPUTS"]

#: q, qd_measured, q_des, qd_des, qdd_des (6 each) and the declared payload (4), for the
#: paper's n = 6 (a build's own count: :attr:`TargetBuild.n_inputs`).
N_INPUTS = 34
_TRAMPOLINE = 0x10000000
_PAINT = 0xA5
_PAINTED = 32 << 10
_MAX_INSTRUCTIONS = 200_000_000
_REGIONS = ("aerogs_step", "aerogs_lookup")


def emulator_available() -> str | None:
    """None if unicorn and pyelftools import, else why not (one line)."""
    try:
        import elftools  # noqa: F401
        import unicorn  # noqa: F401
    except ImportError as exc:
        return f"{exc.name} is not installed (pip install unicorn pyelftools, or the project's test extra)"
    return None


@dataclass(frozen=True)
class StepCount:
    """One emulated step.

    Attributes
    ----------
    commands : ndarray, shape (r + 2n - 4 + k,)
        Rotor thrusts (r, N), joint torques (n - 4, N m), Q (n) and the blend weights (k).
    clusters : ndarray of int, shape (k,)
    instructions : int
        Executed inside ``aerogs_step``.
    lookup : int
        Of those, inside ``aerogs_lookup`` (0 for a law without one: computed torque).
    stack : int
        Bytes of stack used below the stack pointer at ``aerogs_step``'s entry.
    visited : int
        Samples the lookup visited (its own diagnostic).
    """

    commands: np.ndarray
    clusters: np.ndarray
    instructions: int
    lookup: int
    stack: int
    visited: int


class Emulator:
    """A Cortex-M7 build, loaded and ready to step.

    Parameters
    ----------
    build : TargetBuild
    profile : bool
        Also count the instructions of every function (:attr:`profile`, by the symbol
        whose code holds each block), for the cost breakdown of a step.

    Raises
    ------
    CompilerError
        unicorn or pyelftools missing.
    """

    def __init__(self, build: TargetBuild, *, profile: bool = False):
        why = emulator_available()
        if why:
            raise CompilerError(f"no Cortex-M7 emulator: {why}")
        from elftools.elf.elffile import ELFFile
        from unicorn import UC_ARCH_ARM, UC_HOOK_BLOCK, UC_MODE_THUMB, Uc
        from unicorn import arm_const as A

        self.build = build
        self._A = A
        uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
        uc.ctl_set_cpu_model(A.UC_CPU_ARM_CORTEX_M7)
        uc.mem_map(FLASH_BASE, FLASH_SIZE)
        uc.mem_map(RAM_BASE, RAM_SIZE)
        uc.mem_map(_TRAMPOLINE, 0x1000)
        uc.mem_write(_TRAMPOLINE, b"\x00\xbf" * 8)  # nop
        with open(build.elf, "rb") as fh:
            elf = ELFFile(fh)
            for sec in elf.iter_sections():
                if sec["sh_flags"] & 2 and sec["sh_size"]:
                    data = b"\0" * sec["sh_size"] if sec["sh_type"] == "SHT_NOBITS" else sec.data()
                    uc.mem_write(sec["sh_addr"], data)
        # the FPU: CP10 and CP11 full access, FPEXC.EN
        uc.reg_write(A.UC_ARM_REG_C1_C0_2, uc.reg_read(A.UC_ARM_REG_C1_C0_2) | (0xF << 20))
        uc.reg_write(A.UC_ARM_REG_FPEXC, 0x40000000)
        self.uc = uc
        sym = build.symbols
        for name in ("ag_target_reset", "ag_target_step", "ag_target_in", "ag_target_cmd", "ag_target_cluster",
                     "ag_target_diag", "aerogs_step"):  # fmt: skip
            if name not in sym:
                raise InternalError(f"{build.elf.name} has no symbol {name}")
        self._sym = sym
        self._real = "f" if build.precision == "float" else "d"
        # (a law without a lookup has none: the linker dropped it)
        self._entries = {sym[n][0] & ~1: n for n in _REGIONS if n in sym}
        self._lengths: dict = {}
        self._open: list = []
        self._count = 0
        self._region = dict.fromkeys(_REGIONS, 0)
        self._sp_entry = 0
        funcs = sorted((a & ~1, n) for n, (a, size) in sym.items() if size and FLASH_BASE <= a < FLASH_BASE + FLASH_SIZE)
        self._func_start = [a for a, _ in funcs] if profile else None
        self._func_name = [n for _, n in funcs]
        #: instructions per function since the last :meth:`clear_profile` (``profile=True``)
        self.profile: dict = {}
        uc.hook_add(UC_HOOK_BLOCK, self._block)

    # -- counting ---------------------------------------------------------------------
    def _block(self, uc, addr, size, _data) -> None:
        n = self._lengths.get((addr, size))
        if n is None:
            code = bytes(uc.mem_read(addr, size))
            i = n = 0
            while i < size:
                hw = code[i] | (code[i + 1] << 8)
                i += 4 if (hw >> 11) in (0x1D, 0x1E, 0x1F) else 2
                n += 1
            self._lengths[(addr, size)] = n
        name = self._entries.get(addr)
        if name is not None:
            if name == "aerogs_step":
                self._sp_entry = uc.reg_read(self._A.UC_ARM_REG_SP)
            self._open.append((name, uc.reg_read(self._A.UC_ARM_REG_LR) & ~1, self._count))
        elif self._open and addr == self._open[-1][1]:
            name, _, start = self._open.pop()
            self._region[name] += self._count - start
        self._count += n
        if self._func_start is not None:
            f = self._func_name[bisect.bisect_right(self._func_start, addr) - 1]
            self.profile[f] = self.profile.get(f, 0) + n

    def _call(self, name: str) -> None:
        A, uc = self._A, self.uc
        top = RAM_BASE + RAM_SIZE
        uc.mem_write(top - _PAINTED, bytes([_PAINT]) * _PAINTED)
        uc.reg_write(A.UC_ARM_REG_SP, top)
        uc.reg_write(A.UC_ARM_REG_LR, _TRAMPOLINE | 1)
        self._open.clear()
        self._count = 0
        self._region = dict.fromkeys(_REGIONS, 0)
        uc.emu_start(self._sym[name][0] | 1, _TRAMPOLINE, count=_MAX_INSTRUCTIONS)
        if uc.reg_read(A.UC_ARM_REG_PC) & ~1 != _TRAMPOLINE:
            raise InternalError(f"{name} did not return within {_MAX_INSTRUCTIONS} instructions")

    def _stack_used(self) -> int:
        top = RAM_BASE + RAM_SIZE
        painted = bytes(self.uc.mem_read(top - _PAINTED, _PAINTED))
        low = next((i for i, b in enumerate(painted) if b != _PAINT), _PAINTED)
        return max(0, self._sp_entry - (top - _PAINTED + low)) if self._sp_entry else 0

    # -- calls ------------------------------------------------------------------------
    def reset(self) -> None:
        """``aerogs_reset`` of the vehicle state (the filter restarts, caches are dropped)."""
        self._call("ag_target_reset")

    def step(self, inputs) -> StepCount:
        """One ``aerogs_step`` on ``inputs`` (5n + 4,): q, qd_measured, q_des, qd_des, qdd_des, payload."""
        x = np.asarray(inputs, float).reshape(-1)
        ni = self.build.n_inputs
        if x.size != ni:
            raise ValueError(f"a step takes {ni} inputs, not {x.size}")
        r = self._real
        self.uc.mem_write(self._sym["ag_target_in"][0], struct.pack(f"<{ni}{r}", *x))
        self._call("ag_target_step")
        k, no = self.build.k, self.build.n_outputs
        size = struct.calcsize(r)
        cmd = struct.unpack(f"<{no}{r}", self.uc.mem_read(self._sym["ag_target_cmd"][0], no * size))
        cl = struct.unpack(f"<{k}i", self.uc.mem_read(self._sym["ag_target_cluster"][0], 4 * k))
        diag = struct.unpack("<3i", self.uc.mem_read(self._sym["ag_target_diag"][0], 12))
        return StepCount(np.array(cmd, float), np.array(cl, np.int64), self._region["aerogs_step"],
                         self._region["aerogs_lookup"], self._stack_used(), int(diag[0]))  # fmt: skip

