"""The package is a house of floors: a module imports only from its own floor or below, and
no chain of imports comes back to where it started (docs/architecture.md names the floors).

Every ``import`` and ``from ... import`` statement counts, wherever it stands (module level,
inside a function, under ``TYPE_CHECKING``): an import deferred into a function still runs
and still ties the two modules together.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "aerogs_cli"

#: Floors from the ground up, by the first folder (or root module) under ``aerogs_cli``.
FLOORS = {
    "_version": 0,
    "__init__": 11,  # the front door: imports every plugin home
    "core": 1,
    "artifacts": 2,
    "execution": 2,
    "airframe": 3,
    "robust": 3,
    "design": 4,
    "laws": 5,
    "flight": 6,
    "simulation": 6,
    "validation": 7,
    "pipeline": 8,
    "stages": 9,
    "plots": 9,
    "cli": 10,
    "__main__": 11,
}


@dataclass(frozen=True)
class Import:
    source: str  # importing module, dotted
    target: str  # imported module, dotted
    line: int

    def __str__(self) -> str:
        return f"{self.source} (line {self.line}) imports {self.target}"


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the package: dotted name -> file."""
    out = {}
    for path in sorted((root / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports(root: Path = ROOT) -> list[Import]:
    """Every import of a package module by a package module (absolute and relative)."""
    mods = modules(root)
    found = []
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(base + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                # `from pkg import sub` imports the module pkg.sub
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            else:
                continue
            for t in dict.fromkeys(targets):
                while t and t not in mods and "." in t:  # `import pkg.mod.attr` style: the module part
                    t = t.rpartition(".")[0]
                if t in mods and t != name:
                    found.append(Import(name, t, node.lineno))
    return found


def floor(module: str, floors: dict[str, int] = FLOORS) -> int:
    parts = module.split(".")
    key = parts[1] if len(parts) > 1 else "__init__"
    if key not in floors:
        raise KeyError(f"{module} lies in no floor of FLOORS (add its folder there and to docs/architecture.md)")
    return floors[key]


def upward(found: list[Import], floor_of=floor) -> list[Import]:
    return [i for i in found if floor_of(i.target) > floor_of(i.source)]


def circles(found: list[Import]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    graph: dict[str, set[str]] = {}
    for i in found:
        graph.setdefault(i.source, set()).add(i.target)
        graph.setdefault(i.target, set())
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def reexports(root: Path = ROOT) -> list[str]:
    """Names a module (not a package's ``__init__``, whose ``__all__`` is the package's front)
    lists in ``__all__`` but imports from another module: a second import path for one name."""
    out = []
    for name, path in modules(root).items():
        if path.name == "__init__.py":
            continue
        tree = ast.parse(path.read_text(), str(path))
        imported, listed = set(), []
        for node in tree.body:
            if isinstance(node, ast.ImportFrom):
                imported |= {a.asname or a.name for a in node.names}
            elif isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets):
                listed = list(ast.literal_eval(node.value))
        out += [f"{name}.{n}" for n in listed if n in imported]
    return out


# -- the checks ----------------------------------------------------------------------------


def test_every_module_lies_on_a_floor():
    missing = sorted({m.split(".")[1] for m in modules() if "." in m} - set(FLOORS))
    assert not missing, f"folders without a floor in FLOORS: {missing}"


def test_no_import_runs_up_a_floor():
    bad = upward(imports())
    assert not bad, "imports from a higher floor:\n" + "\n".join(
        f"  {i}  (floor {floor(i.source)} -> {floor(i.target)})" for i in bad
    )


def test_no_circle_of_imports():
    found = circles(imports())
    assert not found, "circles of imports:\n" + "\n".join("  " + " <-> ".join(c) for c in found)


def test_the_floor_order_is_the_documented_one():
    """docs/architecture.md lists the floors of FLOORS in the same order."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    folders = [k for k in sorted(FLOORS, key=FLOORS.get) if not k.startswith("_")]
    positions = [text.find(f"`{k}/`") for k in folders]
    assert -1 not in positions, f"docs/architecture.md does not name {folders[positions.index(-1)]}/"
    for k in folders:
        assert f"`{k}/` | {FLOORS[k]} |" in text, f"docs/architecture.md gives {k}/ another floor than {FLOORS[k]}"


def test_one_import_path_per_name():
    """A name is imported from the module that defines it (or its package): no module
    passes on a name it imported itself."""
    bad = reexports()
    assert not bad, "names re-exported by a module that does not define them: " + ", ".join(bad)


#: Longest module, lines (one topic each); generated code aside.
MAX_LINES = 500
GENERATED = ("_generated.py",)


def test_every_module_is_at_most_500_lines():
    long = {p.relative_to(ROOT).as_posix(): n for p in modules().values() if p.name not in GENERATED
            and (n := len(p.read_text().splitlines())) > MAX_LINES}  # fmt: skip
    assert not long, f"modules over {MAX_LINES} lines (split them by topic): {long}"


# -- the checker checks what it says --------------------------------------------------------


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = tmp_path / PACKAGE / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return tmp_path


def test_checker_finds_upward_function_level_and_relative_imports(tmp_path):
    root = _tree(tmp_path, {
        "__init__.py": "",
        "core/__init__.py": "",
        "core/config.py": "def f():\n    from ..laws import registry\n",
        "laws/__init__.py": "",
        "laws/registry.py": "from ..core.config import f\n",
        "cli/__init__.py": "from aerogs_cli.laws.registry import x\n",
    })  # fmt: skip
    found = imports(root)
    assert {(i.source, i.target) for i in found} == {
        ("aerogs_cli.core.config", "aerogs_cli.laws.registry"),
        ("aerogs_cli.laws.registry", "aerogs_cli.core.config"),
        ("aerogs_cli.cli", "aerogs_cli.laws.registry"),
    }
    assert [(i.source, i.line) for i in upward(found)] == [("aerogs_cli.core.config", 2)]
    assert circles(found) == [["aerogs_cli.core.config", "aerogs_cli.laws.registry"]]


def test_checker_sees_a_long_circle_and_not_a_chain(tmp_path):
    files = {"__init__.py": "", "design/__init__.py": ""}
    files.update({f"design/m{i}.py": f"from . import m{(i + 1) % 4}\n" for i in range(4)})
    files["design/tail.py"] = "from .m0 import x\n"
    found = imports(_tree(tmp_path, files))
    assert circles(found) == [[f"aerogs_cli.design.m{i}" for i in range(4)]]
    assert not upward(found)


def test_checker_refuses_a_folder_without_floor():
    with pytest.raises(KeyError, match="no floor"):
        floor("aerogs_cli.attic.thing")


def test_checker_finds_a_re_export_and_leaves_a_package_front_alone(tmp_path):
    root = _tree(tmp_path, {
        "__init__.py": "",
        "robust/__init__.py": "from .grid import log_grid\n__all__ = ['log_grid']\n",
        "robust/grid.py": "def log_grid():\n    pass\n__all__ = ['log_grid']\n",
        "laws/__init__.py": "",
        "laws/base.py": "from ..robust.grid import log_grid\nfrom ..robust import grid as g\n__all__ = ['Law', 'log_grid']\n",
    })  # fmt: skip
    assert reexports(root) == ["aerogs_cli.laws.base.log_grid"]
