"""One rule for a design's identity: is this folder one design, validated, that passed?

Every exit that turns a design folder into something that flies (``aerogs export``,
``aerogs simulate --design``, the library's :func:`aerogs_cli.design.folder.load_design`)
asks :func:`check_design`, and nothing else.  The folder alone answers; no config given
now takes part.  The checks, in order (the first that fails is the refusal):

1. every design artifact (``samples.h5``, ``clusters.h5``, ``bounds.h5``, ``gains.h5``,
   and what they record as inputs, e.g. ``elbow.h5``) is present and reads back with its
   content hash;
2. **stale**: each was made from the files beside it: the content hash it recorded for
   each input is the input's present one (the comparison ``aerogs status`` makes);
3. **mixed**: two artifacts that both depend on a config section or value recorded the
   same hash of it (a ``[model]`` of one design never meets the bounds of another);
4. **unvalidated**: ``validation.h5`` is present and readable;
5. **unchecked**: ``validation.h5`` checked exactly these files (each design artifact's
   content hash is among its recorded inputs) under the same sections as the design
   (so gains edited after validation, with their content hash recomputed, are refused);
6. **failed**: ``validation.h5`` records ``passed = true``.

1-3 mean the folder is not one design: :class:`~aerogs_cli.core.errors.InconsistentDesign`
(exit 2), never flown.  4-5 give :class:`~aerogs_cli.core.errors.UncertifiedDesign` (exit 2)
and 6 :class:`~aerogs_cli.core.errors.FailedDesign` (exit 1, a design check failed); those
three ``--allow-uncertified`` may pass.  Each message is one line naming the reason and
a complete command that remakes the design: ``aerogs run -c CONFIG --artifacts DIR``,
with the config file the artifacts recorded (``config_path``) when it still exists,
else the placeholder ``CONFIG.toml`` for the user to fill.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from ..artifacts import FILENAMES, STAGES, Artifact, read_artifact
from ..artifacts.store import PLACEHOLDER_CONFIG
from ..core.config import toml_name
from ..core.errors import ArtifactError, DesignRefused, FailedDesign, InconsistentDesign, UncertifiedDesign

__all__ = ["DESIGN_STAGES", "VALIDATION_STAGE", "DesignCheck", "check_design", "design_artifact_files", "recorded_config_path",
           "refuse_design_destination"]

#: The stages whose artifacts make a design (their recorded inputs belong to it too).
DESIGN_STAGES = ("sample", "cluster", "bound", "tune")
#: The stage whose artifact certifies a design.
VALIDATION_STAGE = "validate"


def design_artifact_files() -> tuple[str, ...]:
    """File names that mark a folder as a design's (never written over by a mission or an export)."""
    return tuple(FILENAMES[s] for s in STAGES if s != "simulate")


@dataclass(frozen=True)
class DesignCheck:
    """The outcome of :func:`check_design`.

    Attributes
    ----------
    folder : Path
        Absolute.
    artifacts : dict of str to Artifact
        The design's artifacts by stage (``validate`` too when it is readable).
    refusal : DesignRefused or None
        Why the design is not certified (None: it is).  Only an overridable refusal is
        returned here; the others are raised.
    config_path : str
        The recorded config file, if it still exists ("" otherwise).
    """

    folder: Path
    artifacts: dict[str, Artifact]
    refusal: DesignRefused | None = None
    config_path: str = ""

    @property
    def certified(self) -> bool:
        return self.refusal is None

    @property
    def hint(self) -> str:
        """`` -c CONFIG --artifacts DIR`` of this design (a placeholder config if unknown)."""
        return _hint(self.config_path, self.folder)


def _hint(config_path: str, folder: Path) -> str:
    return f" -c {config_path or PLACEHOLDER_CONFIG} --artifacts {folder}"


def recorded_config_path(folder: Path, stages=(VALIDATION_STAGE, "tune", "bound", "cluster", "sample")) -> str:
    """The config file the design's artifacts recorded (the newest stage's first), if it exists."""
    import h5py

    for st in stages:
        path = Path(folder) / FILENAMES[st]
        try:
            with h5py.File(path, "r") as f:
                value = f.attrs.get("config_path", "")
        except (OSError, ValueError):
            continue
        value = value.decode() if isinstance(value, bytes) else str(value)
        if value and os.path.isfile(value):
            return value
    return ""


def _name(stage: str) -> str:
    return FILENAMES[stage]


def _section(sec: str) -> str:
    return f"[{toml_name(sec)}]" if "." not in sec else toml_name(sec)


def check_design(folder: str | Path) -> DesignCheck:
    """Check a design folder's identity (see the module docstring for the rule).

    Returns
    -------
    DesignCheck
        ``refusal`` set when the design is not validated, its validation checked
        something else, or it failed.

    Raises
    ------
    ArtifactError
        The folder or a design artifact is missing or damaged (the message names the
        file and the command that makes it).
    InconsistentDesign
        The artifacts are not one design (stale or mixed).
    """
    folder = Path(os.path.abspath(folder))
    if not folder.is_dir():
        raise ArtifactError(f"design folder {folder} not found: make one with `aerogs run{_hint('', folder)}`")
    config_path = recorded_config_path(folder)
    hint = _hint(config_path, folder)
    remake = f"`aerogs run{hint} --until validate`"
    where = "" if config_path else f" ({PLACEHOLDER_CONFIG}: the config the design was made with)"

    arts: dict[str, Artifact] = {st: read_artifact(folder / _name(st), st, hint) for st in DESIGN_STAGES}
    # the closure of the recorded inputs (elbow.h5 when the cluster count came from it)
    todo = list(DESIGN_STAGES)
    while todo:
        for rec in arts[todo.pop()].inputs:
            st = rec["stage"]
            if st not in arts and st in STAGES:
                arts[st] = read_artifact(folder / _name(st), st, hint)
                todo.append(st)
    order = [s for s in STAGES if s in arts]

    def inconsistent(reason: str, text: str) -> InconsistentDesign:
        return InconsistentDesign(f"design {folder} is {text}; remake it with {remake}{where}", reason, str(folder), remake)

    for st in order:  # stale: made from other inputs than the files beside it
        bad = _changed_inputs(arts[st], arts, order)
        if bad:
            raise inconsistent("stale", f"inconsistent: {_name(st)} was made from another {_name(bad[0])}")
    mixed = _mixed_sections([arts[s] for s in order])
    if mixed:
        a, b, sec = mixed
        raise inconsistent("mixed", f"mixed: {_name(a)} and {_name(b)} were made with different {_section(sec)}")

    def refuse(cls, reason: str, text: str, cmd: str = remake, then: str = "") -> DesignCheck:
        msg = f"design {folder} {text}; {then}remake it with {cmd}{where}"
        return DesignCheck(folder, arts, cls(msg, reason, str(folder), cmd), config_path)

    path = folder / _name(VALIDATION_STAGE)
    if not path.exists():
        return refuse(UncertifiedDesign, "unvalidated", "is not validated (no validation.h5)", then="validate it: ")
    try:
        val = read_artifact(path, VALIDATION_STAGE, hint)
    except ArtifactError as exc:
        why = str(exc).split(": run `")[0].replace(f"{path} ", "", 1)
        return refuse(UncertifiedDesign, "unvalidated", f"is not validated (validation.h5 {why})")
    arts[VALIDATION_STAGE] = val
    recorded = {r["stage"]: r["content_sha256"] for r in val.inputs}
    for st in DESIGN_STAGES:
        if st not in recorded:
            return refuse(UncertifiedDesign, "unchecked", f"is not certified: validation.h5 did not check {_name(st)}")
    bad = _changed_inputs(val, arts, order)
    if bad:
        return refuse(UncertifiedDesign, "unchecked",
                      f"is not certified: validation.h5 checked another {_name(bad[0])} (edited or remade after validation)")  # fmt: skip
    mixed = _mixed_sections([val], [arts[s] for s in order])
    if mixed:
        a, b, sec = mixed
        return refuse(UncertifiedDesign, "unchecked",
                      f"is not certified: {_name(a)} and {_name(b)} were made with different {_section(sec)}")  # fmt: skip
    if not bool(val.attrs.get("passed", False)):
        reasons = val.attrs.get("reasons", [])
        reasons = [reasons] if isinstance(reasons, str) else list(reasons)
        text = f"failed its validation ({'; '.join(map(str, reasons)) or 'passed = false'})"
        return refuse(FailedDesign, "failed", text, cmd=f"`aerogs run{hint}`",
                      then=f"change the design (see {folder / 'validation.md'}) and ")  # fmt: skip
    return DesignCheck(folder, arts, None, config_path)


def _changed_inputs(art: Artifact, arts: dict[str, Artifact], order: list[str]) -> list[str]:
    """The recorded inputs of ``art`` whose present content hash differs, in pipeline order."""
    rec = {r["stage"]: r["content_sha256"] for r in art.inputs}
    return [s for s in order if s in rec and arts[s].content_sha256 != rec[s]]


def _mixed_sections(group: list[Artifact], others: list[Artifact] | None = None):
    """``(stage a, stage b, section)`` of the first config section or value two artifacts
    both depend on with different recorded hashes (within ``group``, or between ``group``
    and ``others``), else None."""
    pairs = [(a, b) for i, a in enumerate(group) for b in group[i + 1 :]] if others is None else \
        [(a, b) for a in group for b in others]  # fmt: skip
    for a, b in pairs:
        sa, sb = _sections(a), _sections(b)
        for sec in sorted(set(sa) & set(sb)):
            if sa[sec] != sb[sec]:
                return a.stage, b.stage, sec
    return None


def _sections(art: Artifact) -> dict[str, str]:
    try:
        return dict(json.loads(art.attrs.get("sections_json", "{}")))
    except (ValueError, TypeError):
        return {}


def refuse_design_destination(out: str | Path, design_folder: str | Path, *, replaces_folder: bool = False) -> Path:
    """Refuse an ``--out`` that would overwrite a design artifact; return it resolved.

    Refused: the design folder itself (symlinks followed), any folder that holds a
    design's artifacts (``samples.h5`` .. ``validation.h5``: another design), a design
    artifact file, and, when the destination is replaced as a whole
    (``replaces_folder``), any folder the design lies inside.

    Raises
    ------
    InputError
    """
    from ..core.errors import InputError

    real = Path(os.path.realpath(out))
    design = Path(os.path.realpath(design_folder))
    names = design_artifact_files()
    if real == design:
        raise InputError(f"--out {out} is the design folder {design}: the design is only read; give --out its own folder")
    if replaces_folder and design.is_relative_to(real):
        raise InputError(f"--out {out} holds the design {design} and would be replaced as a whole: give --out its own folder")
    if real.is_file() and real.name in names:
        raise InputError(f"--out {out} is a design artifact ({real}): give --out its own folder")
    if real.is_dir():
        held = [n for n in names if (real / n).exists()]
        if held:
            raise InputError(f"--out {out} is a design folder (it holds {', '.join(held)}): a mission or an export "
                             "never writes into a design; give --out its own folder")  # fmt: skip
    return real
