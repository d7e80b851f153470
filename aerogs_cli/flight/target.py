"""The exported law built for the flight computer (Arm Cortex-M7, Thumb-2, FPv5 double FPU).

:func:`build_target` cross-compiles an export folder (:mod:`.export`) with a small harness
(one entry point per call the emulator makes, inputs and outputs in static buffers) into
a bare-metal ELF, in float or double, with ``arm-none-eabi-gcc`` and newlib's libm:

    arm-none-eabi-gcc -O2 -mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard
        -std=c99 -ffp-contract=off -fstack-usage -ffunction-sections -fdata-sections
        -nostartfiles -T aerogs_m7.ld -Wl,--gc-sections -Wl,-Map=aerogs-<precision>.map

``-ffp-contract=off`` keeps the arithmetic of the x86 build (no fused multiply-add), so
the two builds round alike.  The memory map is an STM32H7-like part: flash at
0x08000000 (2 MB), RAM at 0x24000000 (512 KB, the stack at its top).

The result carries the ELF, the map, the per-function stack frames (``-fstack-usage``,
completed for library functions from the disassembly), the static worst-case stack of
one step over the call graph, and the flash and RAM the sections take.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from ..core.errors import CompilerError

__all__ = [
    "TARGET", "TOOLCHAIN_PACKAGES", "TARGET_FLAGS", "FLASH_BASE", "RAM_BASE", "RAM_SIZE", "TargetBuild",
    "cross_compiler", "build_target", "HARNESS_ENTRIES",
]  # fmt: skip

TARGET = "cortex-m7"
#: Debian packages of the cross toolchain (compiler, binutils, newlib's libc and libm).
TOOLCHAIN_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi")
TARGET_FLAGS = ("-O2", "-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard", "-std=c99",
                "-ffp-contract=off", "-fstack-usage", "-ffunction-sections", "-fdata-sections", "-Wall")  # fmt: skip
FLASH_BASE, FLASH_SIZE = 0x08000000, 2 << 20
RAM_BASE, RAM_SIZE = 0x24000000, 512 << 10
#: The harness' entry points (called by the emulator and by the x86 build of the same code).
HARNESS_ENTRIES = ("ag_target_reset", "ag_target_step")

_LINKER_SCRIPT = f"""/* aerogs: bare-metal layout for the emulator and a size report (STM32H7-like). */
MEMORY {{
  FLASH (rx)  : ORIGIN = {FLASH_BASE:#010x}, LENGTH = {FLASH_SIZE // 1024}K
  RAM   (rwx) : ORIGIN = {RAM_BASE:#010x}, LENGTH = {RAM_SIZE // 1024}K
}}
ENTRY(ag_target_step)
SECTIONS {{
  .text : {{ KEEP(*(.text.ag_target_*)) *(.text*) }} > FLASH
  .rodata : {{ *(.rodata*) }} > FLASH
  .ARM.exidx : {{ *(.ARM.exidx*) }} > FLASH
  .data : {{ *(.data*) }} > RAM AT > FLASH
  .bss (NOLOAD) : {{ *(.bss*) *(COMMON) }} > RAM
}}
"""

#: Inputs in one array (q, qd_measured, q_des, qd_des, qdd_des: n each, payload: 4);
#: outputs copied after the step (thrusts r, joint torques n - 4, Q n, weights k) and the
#: clusters.  The emulator counts the instructions inside aerogs_step only.
_HARNESS = """/* aerogs target harness: static buffers and two entry points (generated). */
#include "aerogs.h"

#define AG_TARGET_ROTORS (aerogs_default_design.n_rotors > 0 ? aerogs_default_design.n_rotors : 4)

aerogs_real ag_target_in[5 * AEROGS_N + 4];
aerogs_real ag_target_cmd[AEROGS_ROTORS_MAX + AEROGS_JOINTS + AEROGS_N + AEROGS_K_MAX];
int ag_target_cluster[AEROGS_K_MAX];
long ag_target_diag[3];
static aerogs_state ag_target_state;
static aerogs_output ag_target_out;

aerogs_real *ag_target_inputs(void) { return ag_target_in; }
aerogs_real *ag_target_commands(void) { return ag_target_cmd; }
int *ag_target_clusters(void) { return ag_target_cluster; }
long *ag_target_diagnostics(void) { return ag_target_diag; }

void ag_target_reset(void)
{
    aerogs_reset(&ag_target_state);
}

void ag_target_step(void)
{
    const aerogs_real *in = ag_target_in;
    const int r = AG_TARGET_ROTORS;
    int i;
    aerogs_step(&ag_target_state, in, in + AEROGS_N, in + 2 * AEROGS_N, in + 3 * AEROGS_N, in + 4 * AEROGS_N,
                in + 5 * AEROGS_N, &ag_target_out);
    for (i = 0; i < r; ++i) {
        ag_target_cmd[i] = ag_target_out.thrust[i];
    }
    for (i = 0; i < AEROGS_JOINTS; ++i) {
        ag_target_cmd[r + i] = ag_target_out.joint_torque[i];
    }
    for (i = 0; i < AEROGS_N; ++i) {
        ag_target_cmd[r + AEROGS_JOINTS + i] = ag_target_out.Q[i];
    }
    for (i = 0; i < aerogs_default_design.k; ++i) {
        ag_target_cmd[r + AEROGS_JOINTS + AEROGS_N + i] = ag_target_out.weight[i];
        ag_target_cluster[i] = ag_target_out.cluster[i];
    }
    ag_target_diag[0] = ag_target_state.visited;
    ag_target_diag[1] = ag_target_state.visited_max;
    ag_target_diag[2] = ag_target_state.exhaustive;
}
"""


@dataclass(frozen=True)
class TargetBuild:
    """One cross-compiled export.

    Attributes
    ----------
    precision : {"float", "double"}
    elf, map_file : Path
    frames : dict
        Stack frame of every function of the step's call graph, bytes.
    calls : dict
        Callees of every function (direct calls and tail calls).
    static_stack : int
        Worst-case stack of one ``aerogs_step`` call over the call graph, bytes.
    stack_path : list of str
        The call chain that attains it.
    sections : dict
        Bytes of each allocated section.
    tables_bytes : int
        Bytes of the design's const tables (``ag_*`` objects in .rodata).
    k : int
        Clusters blended (outputs of a step; 0 for computed torque).
    n, n_rotors : int
        Degrees of freedom and rotors of the design (the step's inputs and commands).
    pruned : tuple of (caller, callee)
        Call-graph edges left out of the static stack because the code cannot take them
        (:func:`_prune_large_trig`).
    """

    precision: str
    elf: Path
    map_file: Path
    frames: dict
    calls: dict
    static_stack: int
    stack_path: list
    sections: dict
    tables_bytes: int
    k: int
    symbols: dict = field(default_factory=dict)
    defines: tuple = ()
    n: int = 6
    n_rotors: int = 4
    pruned: tuple = ()

    @property
    def n_inputs(self) -> int:
        """Inputs of one step: q, qd_measured, q_des, qd_des, qdd_des (n each), the payload (4)."""
        return 5 * self.n + 4

    @property
    def n_commands(self) -> int:
        """Rotor thrusts and joint torques: the leading entries of a step's outputs."""
        return self.n_rotors + self.n - 4

    @property
    def n_outputs(self) -> int:
        """Outputs of one step: thrusts, joint torques, Q (n), the blend weights (k)."""
        return self.n_commands + self.n + self.k

    @property
    def flash(self) -> int:
        """Code, constants and the initial image of .data, bytes."""
        s = self.sections
        return sum(s.get(n, 0) for n in (".text", ".rodata", ".ARM.exidx", ".data"))

    @property
    def ram(self) -> int:
        """Static data (.data, .bss: the vehicle state, buffers, newlib's), bytes; the stack comes on top."""
        return self.sections.get(".data", 0) + self.sections.get(".bss", 0)


def cross_compiler() -> str:
    """Path of ``arm-none-eabi-gcc``.

    Raises
    ------
    CompilerError
        Not installed (the message names the Debian packages).
    """
    path = shutil.which("arm-none-eabi-gcc")
    if path is None or shutil.which("arm-none-eabi-objdump") is None:
        raise CompilerError(
            "no Cortex-M7 cross compiler: arm-none-eabi-gcc not found "
            f"(install the Debian packages {' and '.join(TOOLCHAIN_PACKAGES)})"
        )
    return path


def harness_source() -> str:
    """The harness C source (also compiled for x86 by :mod:`.target_check`)."""
    return _HARNESS


def _run(cmd: list[str], what: str, cwd: Path | None = None) -> str:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    except OSError as exc:
        raise CompilerError(f"{cmd[0]} could not run: {exc}") from None
    if proc.returncode != 0:
        lines = proc.stderr.splitlines()
        first = next((ln for ln in lines if "error" in ln), (lines or ["(no message)"])[0])
        raise CompilerError(f"{Path(cmd[0]).name} failed {what}: {first.strip()}")
    return proc.stdout


def build_target(export_folder: Path, out: Path, precision: str = "float", *, defines: tuple = ()) -> TargetBuild:
    """Cross-compile the export in ``export_folder`` for the Cortex-M7.

    Parameters
    ----------
    export_folder : Path
        Holds ``aerogs.h`` and ``aerogs.c`` (``aerogs export``).
    out : Path
        Receives ``aerogs-<precision>.elf``, ``.map``, the ``.su`` files, the harness and
        the linker script.
    precision : {"float", "double"}
    defines : tuple of str
        Extra macros (``AEROGS_ACK_UNCERTIFIED`` for an export of an uncertified design).

    Raises
    ------
    CompilerError
        No cross toolchain, or it failed.
    """
    if precision not in ("float", "double"):
        raise ValueError(f"unknown precision {precision!r}")
    gcc = cross_compiler()
    export_folder, out = Path(export_folder), Path(out)
    for name in ("aerogs.h", "aerogs.c"):
        if not (export_folder / name).is_file():
            raise CompilerError(f"{export_folder} holds no {name} (run aerogs export first)")
    out.mkdir(parents=True, exist_ok=True)
    (out / "aerogs_target.c").write_text(_HARNESS)
    (out / "aerogs_m7.ld").write_text(_LINKER_SCRIPT)
    stem = f"aerogs-{precision}"
    elf, map_file = out / f"{stem}.elf", out / f"{stem}.map"
    defs = (["-DAEROGS_FLOAT"] if precision == "float" else []) + [f"-D{m}" for m in defines]
    cmd = [gcc, *TARGET_FLAGS, *defs, "-I", str(export_folder), "-nostartfiles", "-T", str(out / "aerogs_m7.ld"),
           "-Wl,--gc-sections", f"-Wl,-Map={map_file}", "-o", str(elf), str(out / "aerogs_target.c"),
           str(export_folder / "aerogs.c"), "-lm"]  # fmt: skip
    _run(cmd, f"building {elf.name}", cwd=out)
    su = _stack_usage(out, stem)
    disasm = _run([str(Path(gcc).with_name("arm-none-eabi-objdump")), "-d", str(elf)], f"reading {elf.name}")
    frames, calls = _frames_and_calls(disasm)
    frames.update({k: v for k, v in su.items() if k in frames})
    pruned = _prune_large_trig(calls, (export_folder / "aerogs.c").read_text(), precision)
    static, path = _worst_stack("aerogs_step", frames, calls)
    sections, symbols, tables = _elf_layout(elf)
    k, n, rotors = _design_sizes(export_folder)
    return TargetBuild(precision, elf, map_file, frames, calls, static, path, sections, tables, k, symbols,
                       tuple(defines), n, rotors, pruned)


def _stack_usage(out: Path, stem: str) -> dict:
    """Frames from gcc's ``-fstack-usage`` files (the files gcc wrote next to the ELF)."""
    frames = {}
    for su in out.glob(f"{stem}*.su"):
        for line in su.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) >= 2 and parts[1].strip().isdigit():
                frames[parts[0].rsplit(":", 1)[-1]] = int(parts[1])
    return frames


_FUNC = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
_REGS = re.compile(r"\{([^}]*)\}")
_CALL = re.compile(r"\t(bl|b\.w|b)\s+[0-9a-f]+ <([^>+]+)>")


def _reg_count(text: str) -> int:
    n = 0
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"[rds](\d+)-[rds](\d+)", part)
        n += int(m.group(2)) - int(m.group(1)) + 1 if m else (1 if part else 0)
    return n


def _frames_and_calls(disasm: str) -> tuple[dict, dict]:
    """Stack frame (push, vpush, sub sp) and callees of every function in ``objdump -d`` text.

    A frame is the sum of every push and ``sub sp`` in the function's body: an upper bound
    for functions that adjust the stack on several paths.
    """
    frames: dict = {}
    calls: dict = {}
    cur = None
    for line in disasm.splitlines():
        m = _FUNC.match(line)
        if m:
            cur = m.group(2)
            frames[cur], calls[cur] = 0, set()
            continue
        if cur is None or "\t" not in line:
            continue
        ins = line.split("\t", 2)[-1] if line.count("\t") >= 2 else ""
        op = ins.split()[0] if ins.split() else ""
        if op in ("push", "push.w", "stmdb") and ("sp!" in ins or op.startswith("push")):
            r = _REGS.search(ins)
            frames[cur] += 4 * _reg_count(r.group(1)) if r else 0
        elif op == "vpush":
            r = _REGS.search(ins)
            if r:
                frames[cur] += (8 if "d" in r.group(1) else 4) * _reg_count(r.group(1))
        elif op in ("sub", "sub.w", "subw") and re.match(r"(sub|sub\.w|subw)\s+sp,\s*(sp,\s*)?#(\d+)", ins):
            frames[cur] += int(re.match(r"\S+\s+sp,\s*(sp,\s*)?#(\d+)", ins).group(2))
        elif op.startswith("str") and "[sp, #-" in ins and "]!" in ins:
            frames[cur] += int(re.search(r"\[sp, #-(\d+)\]!", ins).group(1))
        c = _CALL.search(line)
        if c and c.group(2) != cur:
            calls[cur].add(c.group(2))
    return frames, {k: sorted(v) for k, v in calls.items()}


#: newlib's large-argument trigonometric reduction, and the smallest |x| that reaches it:
#: 2^19 pi/2 in double (fdlibm's __ieee754_rem_pio2), 2^7 pi/2 in float.
LARGE_TRIG = {"double": ("__kernel_rem_pio2", 2.0**19 * 1.5707963267948966),
              "float": ("__kernel_rem_pio2f", 2.0**7 * 1.5707963267948966)}  # fmt: skip
_WRAP = re.compile(r"#define AG_TRIG_WRAP ([0-9.eE+]+)f?\b")


def _prune_large_trig(calls: dict, source: str, precision: str) -> tuple:
    """Drop the call-graph edges into the libm's large-argument reduction when the law's
    sines and cosines cannot reach it: every one goes through AG_SIN / AG_COS
    (``c/aerogs_math.h``), which wrap an argument above ``AG_TRIG_WRAP`` into (-2 pi, 2 pi)
    first; the export's value for this precision must lie below the threshold.  Returns
    the dropped (caller, callee) edges (none if the source has no such bound)."""
    values = [float(v) for v in _WRAP.findall(source)]  # the float branch first, then double
    if len(values) != 2:
        return ()
    callee, threshold = LARGE_TRIG[precision]
    if not values[0 if precision == "float" else 1] < threshold:
        return ()
    dropped = []
    for caller, callees in calls.items():
        if callee in callees:
            calls[caller] = [c for c in callees if c != callee]
            dropped.append((caller, callee))
    return tuple(dropped)


def _worst_stack(root: str, frames: dict, calls: dict) -> tuple[int, list]:
    """Deepest frame sum over the call graph from ``root`` (tail calls counted as calls:
    an upper bound).

    Raises
    ------
    CompilerError
        Recursion (no static bound).
    """
    memo: dict = {}

    def walk(f: str, seen: tuple) -> tuple[int, list]:
        if f in seen:
            raise CompilerError(f"recursion through {f}: the stack has no static bound")
        if f in memo:
            return memo[f]
        best, path = 0, []
        for g in calls.get(f, ()):
            d, p = walk(g, seen + (f,))
            if d > best:
                best, path = d, p
        memo[f] = (frames.get(f, 0) + best, [f] + path)
        return memo[f]

    return walk(root, ())


def _elf_layout(elf: Path) -> tuple[dict, dict, int]:
    """(section sizes, symbol name -> (address, size), bytes of the design tables)."""
    from elftools.elf.elffile import ELFFile

    with open(elf, "rb") as fh:
        e = ELFFile(fh)
        sections = {s.name: int(s["sh_size"]) for s in e.iter_sections() if s["sh_flags"] & 2 and s["sh_size"]}
        symbols = {}
        rodata = e.get_section_by_name(".rodata")
        lo = rodata["sh_addr"] if rodata else 0
        hi = lo + (rodata["sh_size"] if rodata else 0)
        tables = 0
        for s in e.get_section_by_name(".symtab").iter_symbols():
            if s["st_info"]["type"] in ("STT_FUNC", "STT_OBJECT") and s.name:
                symbols[s.name] = (int(s["st_value"]), int(s["st_size"]))
                if s["st_info"]["type"] == "STT_OBJECT" and s.name.startswith("ag_") and lo <= s["st_value"] < hi:
                    tables += int(s["st_size"])
    return sections, symbols, tables


def _design_sizes(export_folder: Path) -> tuple[int, int, int]:
    """(k, n, rotors) of an export, from its ``aerogs_tables.json``.

    Raises
    ------
    CompilerError
        The folder's JSON is missing or unreadable (not an export).
    """
    import json

    path = Path(export_folder) / "aerogs_tables.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        return int(doc["k"]), int(doc.get("n", 6)), len(doc["actuation"]["alloc"][0])
    except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        raise CompilerError(f"{path} is not an export's table file ({exc}); run aerogs export first") from None
