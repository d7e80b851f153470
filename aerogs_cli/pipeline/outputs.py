"""A stage's other outputs (figures, reports): written atomically, recorded with their hashes."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Callable

from ..core.errors import StorageError, os_error_message
from .spec import StageOutput, StageSpec, registry

__all__ = ["OUTPUTS_DIR", "outputs_record"]


# --------------------------------------------------------------------------------------
# a stage's other outputs (figures, reports): written atomically, recorded with hashes
# --------------------------------------------------------------------------------------


#: Hidden subfolder of an artifacts folder with one record per stage of its figures and reports.
OUTPUTS_DIR = ".outputs"


def outputs_record(folder: Path, stage: str) -> Path:
    """The hidden file that records a stage's figures and reports and their hashes."""
    return Path(folder) / OUTPUTS_DIR / f"{registry()[stage].filename}.json"


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _write_output(folder: Path, name: str, draw: Callable[[Path], None]) -> Path:
    """Draw one figure or report to a temporary file beside it, then move it into place."""
    final = folder / name
    for old in folder.glob(f".{name}.*.tmp{final.suffix}"):
        old.unlink(missing_ok=True)  # left by a killed run (the folder lock is held)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=f".tmp{final.suffix}", dir=folder)
        os.close(fd)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "write", final)) from None
    try:
        draw(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, final)
    except OSError as exc:  # a full disk, mostly: named by the file it was writing
        Path(tmp).unlink(missing_ok=True)
        raise StorageError(os_error_message(exc, "write", final)) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return final


def _read_record(folder: Path, stage: str) -> dict | None:
    try:
        return json.loads(outputs_record(folder, stage).read_text())
    except (OSError, ValueError):
        return None


def _outputs_reasons(folder: Path, stage: str, content_sha256: str) -> list[str]:
    """Why a stage's recorded figures and reports are not what its artifact made.

    A stage that declares none is never stale for them.  Without a record (the ``*.h5``
    files copied alone) the reason names each declared output not in the folder, and
    those present, which cannot be checked without their recorded hashes.
    """
    spec = registry()[stage]
    rec = _read_record(folder, stage)
    if rec is None or not isinstance(rec.get("files"), dict):
        if not spec.outputs:
            return []
        absent = [n for n in spec.outputs if not (Path(folder) / n).is_file()]
        present = [n for n in spec.outputs if n not in absent]
        parts = ([f"{', '.join(absent)} not in the folder"] if absent else []) + (
            [f"{', '.join(present)} present but unverifiable"] if present else [])  # fmt: skip
        return [f"its outputs have no record in {OUTPUTS_DIR}/ ({'; '.join(parts)})"]
    if rec.get("artifact_sha256") != content_sha256:
        return ["its figures and reports were made from another artifact"]
    reasons = []
    for name, digest in sorted(rec["files"].items()):
        path = Path(folder) / name
        if not path.is_file():
            reasons.append(f"output {name} is missing")
        elif _file_sha256(path) != digest:
            reasons.append(f"output {name} is damaged or was modified")
    return reasons


def _write_outputs(folder: Path, stage: str, spec: StageSpec, out: StageOutput, content: str) -> list[Path]:
    """Draw the figures and reports atomically, record their hashes, remove leftovers."""
    record = outputs_record(folder, stage)
    previous = _read_record(folder, stage) or {}
    record.unlink(missing_ok=True)  # until every output is in place, none is trusted
    figures, hashes = [], {}
    for fname, draw in out.figures.items():
        fpath = _write_output(folder, fname, draw)
        figures.append(fpath)
        hashes[fname] = _file_sha256(fpath)
    leftovers = set(spec.outputs) | set(previous.get("files", {}) if isinstance(previous.get("files"), dict) else ())
    for name in sorted(leftovers - set(hashes)):
        (folder / name).unlink(missing_ok=True)
    text = json.dumps({"stage": stage, "artifact_sha256": content, "files": hashes}, sort_keys=True, indent=1)
    record.parent.mkdir(exist_ok=True)
    _write_output(record.parent, record.name, lambda p: p.write_text(text))
    return figures
