"""Where an export may be written: never over a design, only over an earlier export."""

from __future__ import annotations

import json
from pathlib import Path

from ..core.errors import InputError
from ..design.check import refuse_design_destination

__all__ = ["EXPORT_FILES", "check_export_destination"]


#: The files of an export folder (an existing folder is replaced only if it is one).
EXPORT_FILES = ("aerogs.h", "aerogs.c", "example.c", "aerogs_tables.json")


def check_export_destination(out: Path, design_folder: Path) -> Path:
    """The folder an export may replace: not the design, nothing holding or above a design,
    and, if it exists, an earlier export (or empty).  Returns it resolved (symlinks followed).

    Raises
    ------
    InputError
        ``out`` would overwrite a design artifact or a folder that is not an export.
    """
    real = refuse_design_destination(out, design_folder, replaces_folder=True)
    if real.exists():
        if not real.is_dir():
            raise InputError(f"--out {out} is a file, not a folder: give the export its own folder")
        names = {p.name for p in real.iterdir()}
        is_export = "aerogs_tables.json" in names and _is_export_json(real / "aerogs_tables.json")
        if names and not is_export:
            raise InputError(f"--out {out} is not an aerogs export (it holds {', '.join(sorted(names)[:3])}"
                             f"{', ...' if len(names) > 3 else ''}) and would be replaced as a whole: "
                             "give the export its own folder")  # fmt: skip
    return real


def _is_export_json(path: Path) -> bool:
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("schema") == "aerogs-law-tables"
    except (OSError, ValueError, AttributeError):
        return False
