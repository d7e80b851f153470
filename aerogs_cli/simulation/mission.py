"""Fly a mission on a finished design without touching it.

A *design* is a folder with ``samples.h5``, ``clusters.h5``, ``bounds.h5`` and
``gains.h5`` that belong together (each records the content hash of the inputs it was
made from).  A *mission* is a scenario and simulation settings: the ``[scenario]`` and
``[simulate]`` tables of a TOML file; every other value (model, sampling, clustering,
bounds, scheduler, tuning) comes from the design's recorded config, so a mission can
never disagree with the design it flies.  The run is written to its own folder; the
design folder is only read.

The design is read by :func:`aerogs_cli.design.folder.load_design` (the public design API).
"""

from __future__ import annotations

import json
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from pydantic import ValidationError

from ..core.config import Config, load_config, toml_name, validation_message
from ..design.folder import DESIGN_STAGES, Design, load_design
from ..core.errors import ConfigError

__all__ = ["DESIGN_STAGES", "MISSION_SECTIONS", "Design", "load_design", "mission_config"]

#: The only tables a mission file contributes.
MISSION_SECTIONS = ("scenario", "simulate")


def mission_config(design: Design, path: str | Path) -> tuple[Config, list[str]]:
    """The design's config with the mission file's ``[scenario]`` and ``[simulate]``.

    Missing keys of those two tables take the defaults.  Other tables of the mission
    file (a copy of a whole design config, say) are ignored; where one differs from
    the design's, a note says so.

    Returns
    -------
    cfg : Config
    notes : list of str
        One line per ignored table that differs from the design.

    Raises
    ------
    ConfigError
        The file is missing, not TOML, or its two tables are invalid.
    """
    path = Path(path)
    full = _whole_config(path)
    data = tomllib.loads(path.read_text(encoding="utf-8"))  # readable: _whole_config read it
    merged = design.cfg.model_dump(mode="python", by_alias=True)
    for name in MISSION_SECTIONS:
        merged[name] = data.get(name, {})
    try:
        cfg = Config.model_validate(merged)
    except ValidationError as exc:
        raise ConfigError(f"invalid mission {path}: {validation_message(exc)}") from None
    notes = []
    ignored = [k for k in data if k not in MISSION_SECTIONS]
    for name in ignored:
        attr = "validation" if name == "validate" else name
        if full is None or getattr(full, attr, None) != getattr(design.cfg, attr, None):
            notes.append(f"[{toml_name(attr)}] of {path} is ignored: a mission flies the design's ({design.folder})")
    return cfg, notes


def _whole_config(path: Path) -> Config | None:
    """The mission file as a whole config, or None when only its two tables are valid
    (unreadable text is an error)."""
    try:
        return load_config(path)
    except ConfigError as exc:
        text = str(exc)
        if "not found" in text or "cannot read" in text or "not UTF-8" in text or "not valid TOML" in text:
            raise
        return None
