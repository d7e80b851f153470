"""The online law as C code: tables from a design, the C runtime, export and closed loop.

* :mod:`.tables`, :mod:`.lookup`: every constant of the law as flat tables.
* :mod:`.build`: the C runtime library, compiled on first use and cached by content hash.
* :mod:`.law`: the C law and the C flight step from Python (cffi).

The names of :mod:`.law`, :mod:`.lookup` and :mod:`.tables` are imported on first use, so
that :mod:`.build` alone (the robust analysis' C kernel uses it) does not import the
controller design.
"""

from importlib import import_module

from .build import Runtime, load_runtime

_LAZY = {
    "CDesign": ".law",
    "CompiledLaw": ".law",
    "CFlightController": ".law",
    "LookupTables": ".lookup",
    "lookup_tables": ".lookup",
    "LawTables": ".tables",
    "law_tables": ".tables",
    "read_design_artifacts": ".tables",
}

__all__ = [
    "Runtime",
    "load_runtime",
    "CDesign",
    "CompiledLaw",
    "CFlightController",
    "LookupTables",
    "lookup_tables",
    "LawTables",
    "law_tables",
    "read_design_artifacts",
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
