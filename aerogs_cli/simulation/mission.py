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

import hashlib
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from pydantic import ValidationError

from ..core.config import Config, load_config, toml_name, validation_message
from ..core.errors import ConfigError, InputError
from ..design.folder import Design

__all__ = ["MISSION_SECTIONS", "mission_config", "default_run_folder",
           "refuse_other_mission"]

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


def default_run_folder(mission: str | Path) -> Path:
    """``runs/<mission file stem>`` (relative to the working directory)."""
    return Path("runs") / Path(mission).stem


def refuse_other_mission(folder: Path, mission: str | Path, design_dir: str | Path) -> None:
    """Refuse the default run folder when it holds the run of another mission file.

    Two missions named ``m.toml`` in two folders share the default ``runs/m``; the run
    records its mission file (``config_path``), so the second is refused (with an
    ``--out`` of its own to pass) instead of overwriting the first.  The same mission
    file again replaces its own run.

    Raises
    ------
    InputError
    """
    import h5py

    run = Path(folder) / "simulation.h5"
    if not run.exists():
        return
    try:
        with h5py.File(run, "r") as f:
            recorded = f.attrs.get("config_path", "")
    except (OSError, ValueError):
        recorded = ""
    recorded = recorded.decode() if isinstance(recorded, bytes) else str(recorded)
    mine = os.path.abspath(mission)
    if recorded == mine:
        return
    shown = default_run_folder(mission)
    other = f"of {recorded}" if recorded else "of another mission"
    tag = hashlib.sha256(os.path.realpath(mission).encode()).hexdigest()[:6]
    raise InputError(
        f"{shown} holds the run {other}: fly this one into its own folder with "
        f"`aerogs simulate --design {design_dir} -c {mission} --out {shown}-{tag}`"
    )
