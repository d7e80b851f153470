"""Architecture counts of a checkout: files, lines, upward imports, circles, ways to build a
controller, the largest module (issue 19's closing note).

    git worktree add /tmp/aerogs-old 04b2696          # the layout before issue 19
    python benchmarks/architecture.py /tmp/aerogs-old .  --out benchmarks/results/architecture.md

Each CHECKOUT is a folder holding ``aerogs_cli/``.  The import graph is read the way
``tests/test_layers.py`` reads it (every import statement, module level or not; its
functions are used here).  A module's floor is the one of ``FLOORS`` there; the flat
modules of the older layout get the floor of the folder their topic lives in now
(:data:`OLD_FLOORS`: ``config.py`` is core's, ``control/factory.py`` laws', ...).

A *way to build a controller* is a function that turns a controller's name into a built law:
it calls the controller registry's entry (``CONTROLLERS.get(name)`` / ``.lookup(name)`` /
``[name]`` and then the entry or its ``build``), or it passes its own ``name`` parameter on to
such a function and returns what that gives (alone or in a tuple).  Only the floors below
the stages count: a stage or a command flies a law, it offers no way to build one.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tests.test_layers import FLOORS, GENERATED, MAX_LINES, circles, imports, modules, upward  # noqa: E402

PACKAGE = "aerogs_cli"

#: The older flat layout's modules, by the floor of the folder their topic lives in now.
OLD_FLOORS = {
    "config": 1, "errors": 1, "toml_writer": 1, "limits": 1,
    "workers": 2,
    "model": 3,
    "bounds": 4, "calibration": 4, "clustering": 4, "elbow": 4, "sampling": 4, "velocity_box": 4, "tuning": 4,
    "formulations": 4, "control.scheduler": 4, "control.design": 4,
    "control": 5, "controllers": 5, "control.controllers": 5, "control.factory": 5,
    "compiled": 6, "mission": 6,
    "coverage": 7, "envelope": 7,
    "contract": 8,
}  # fmt: skip


def floor_of(module: str) -> int:
    parts = module.split(".")[1:] or ["__init__"]
    for key in (".".join(parts[:2]), parts[0]):
        if key in OLD_FLOORS:
            return OLD_FLOORS[key]
        if key in FLOORS:
            return FLOORS[key]
    raise KeyError(f"{module}: no floor (add it to OLD_FLOORS)")


@dataclass(frozen=True)
class Counts:
    checkout: str
    files: int
    lines: int
    lines_generated: int
    upward: int
    circles: int
    largest_circle: int
    builders: tuple[str, ...]
    largest: tuple[str, int]
    over_500: int


def _names_from_registry(fn: ast.AST) -> set[str]:
    """Local names bound to an expression that reads ``CONTROLLERS``."""
    out = set()
    for node in ast.walk(fn):
        if isinstance(node, ast.Assign) and any(isinstance(n, ast.Name) and n.id == "CONTROLLERS"
                                                for n in ast.walk(node.value)):  # fmt: skip
            out |= {t.id for t in node.targets if isinstance(t, ast.Name)}
    return out


def _calls_entry(fn: ast.AST) -> bool:
    entries = _names_from_registry(fn)
    for node in ast.walk(fn):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name) and f.id in entries:
            return True
        if isinstance(f, ast.Attribute) and f.attr == "build" and isinstance(f.value, ast.Name) and f.value.id in entries:
            return True
        if isinstance(f, (ast.Call, ast.Subscript)) and any(isinstance(n, ast.Name) and n.id == "CONTROLLERS"
                                                            for n in ast.walk(f)):  # fmt: skip
            return True
    return False


def _returned(fn: ast.AST) -> set[str]:
    """Names returned by ``fn`` (alone or inside a returned tuple)."""
    out = set()
    for node in ast.walk(fn):
        if isinstance(node, ast.Return) and node.value is not None:
            vals = node.value.elts if isinstance(node.value, ast.Tuple) else [node.value]
            out |= {v.id for v in vals if isinstance(v, ast.Name)}
    return out


def _passes_name_to(fn: ast.AST, builders: set[str]) -> bool:
    params = {a.arg for a in fn.args.args + fn.args.kwonlyargs}
    if "name" not in params:
        return False
    ret = _returned(fn)
    for node in ast.walk(fn):
        call = None
        if isinstance(node, ast.Return) and isinstance(node.value, ast.Call):
            call = node.value
        elif isinstance(node, ast.Assign) and isinstance(node.value, (ast.Call, ast.IfExp)):
            if any(isinstance(t, ast.Name) and t.id in ret for t in node.targets):
                calls = [node.value] if isinstance(node.value, ast.Call) else [node.value.body, node.value.orelse]
                for c in calls:
                    if isinstance(c, ast.Call) and _is_builder_call(c, builders):
                        return True
        if call is not None and _is_builder_call(call, builders):
            return True
    return False


def _is_builder_call(call: ast.Call, builders: set[str]) -> bool:
    f = call.func
    name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
    first = call.args[0] if call.args else None
    return name in builders and isinstance(first, ast.Name) and first.id == "name"


def controller_builders(root: Path) -> tuple[str, ...]:
    funcs = []  # (qualified name, short name, node)
    for mod, path in modules(root).items():
        if floor_of(mod) >= FLOORS["stages"]:
            continue
        tree = ast.parse(path.read_text(), str(path))
        for top in tree.body:
            inner = top.body if isinstance(top, ast.ClassDef) else [top]
            for fn in inner:
                if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    qual = f"{mod}.{top.name}.{fn.name}" if fn is not top else f"{mod}.{fn.name}"
                    funcs.append((qual, fn.name, fn))
    found = {q for q, _, fn in funcs if _calls_entry(fn) and "name" in {a.arg for a in fn.args.args + fn.args.kwonlyargs}}
    while True:
        short = {q.rsplit(".", 1)[1] for q in found}
        more = {q for q, _, fn in funcs if q not in found and _passes_name_to(fn, short)}
        if not more:
            return tuple(sorted(found))
        found |= more


def label(checkout: Path) -> str:
    """The checkout's commit (short), or its path when it is not a git work tree."""
    import subprocess

    out = subprocess.run(["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() if out.returncode == 0 else str(checkout)


def count(checkout: Path) -> Counts:
    mods = modules(checkout)
    sizes = {path.relative_to(checkout).as_posix(): len(path.read_text().splitlines()) for path in mods.values()}
    plain = {p: n for p, n in sizes.items() if Path(p).name not in GENERATED}
    found = imports(checkout)
    circ = circles(found)
    largest = max(plain.items(), key=lambda kv: kv[1])
    return Counts(
        checkout=label(checkout), files=len(sizes), lines=sum(plain.values()), lines_generated=sum(sizes.values()) - sum(plain.values()),
        upward=len(upward(found, floor_of)), circles=len(circ), largest_circle=max((len(c) for c in circ), default=0),
        builders=controller_builders(checkout), largest=largest, over_500=sum(n > MAX_LINES for n in plain.values()),
    )  # fmt: skip


def table(rows: list[Counts]) -> str:
    head = "| | " + " | ".join(f"`{r.checkout}`" for r in rows) + " |\n|---|" + "---|" * len(rows) + "\n"
    lines = [
        ("Python modules in `aerogs_cli/`", [str(r.files) for r in rows]),
        ("lines (generated code aside)", [f"{r.lines:,} (+ {r.lines_generated:,} generated)" for r in rows]),
        ("imports from a higher floor", [str(r.upward) for r in rows]),
        ("circles of imports (modules in the largest)", [f"{r.circles} ({r.largest_circle})" for r in rows]),
        ("ways to build a controller", [f"{len(r.builders)}: " + ", ".join(f"`{b.removeprefix(PACKAGE + '.')}`" for b in r.builders)
                                        for r in rows]),  # fmt: skip
        ("largest module (lines)", [f"`{r.largest[0]}` ({r.largest[1]})" for r in rows]),
        (f"modules over {MAX_LINES} lines", [str(r.over_500) for r in rows]),
    ]
    return head + "".join(f"| {k} | " + " | ".join(v) + " |\n" for k, v in lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkouts", nargs="*", type=Path, default=[ROOT])
    ap.add_argument("--out", type=Path, help="write the table (markdown) there too")
    args = ap.parse_args()
    text = table([count(c) for c in args.checkouts])
    print(text, end="")
    if args.out:
        cmd = " ".join(["python", "benchmarks/architecture.py", *map(str, args.checkouts), "--out", str(args.out)])
        import datetime

        args.out.write_text(f"# Architecture counts (issue 19)\n\n`{cmd}` ({datetime.date.today()}; columns named by "
                            f"commit)\n\n{__doc__.split(chr(10) * 2, 2)[2]}\n{text}")


if __name__ == "__main__":
    main()
