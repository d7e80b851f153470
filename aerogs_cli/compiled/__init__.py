"""The online law as C code: tables from a design, the C runtime, export and closed loop.

* :mod:`.tables`, :mod:`.lookup`: every constant of the law as flat tables.
* :mod:`.build`: the C runtime library, compiled on first use and cached by content hash.
* :mod:`.law`: the C law and the C flight step from Python (cffi).
"""

from .build import Runtime, load_runtime
from .law import CDesign, CFlightController, CompiledLaw
from .lookup import LookupTables, lookup_tables
from .tables import LawTables, design_controller, law_tables, read_design_artifacts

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
    "design_controller",
    "read_design_artifacts",
]
