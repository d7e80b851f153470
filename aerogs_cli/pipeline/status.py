"""What each artifact is now: missing, fresh or stale, and why (DVC-style: the config a
stage declares now against what its artifact recorded, content hashes of inputs and outputs)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..artifacts import SCHEMA_VERSION, read_artifact
from ..core.config import Config, toml_name
from ..core.errors import ArtifactError
from .outputs import _outputs_reasons
from .spec import registry, stage_order, stage_section_hashes

__all__ = ["StageStatus", "status"]


@dataclass(frozen=True)
class StageStatus:
    """Where one stage stands: ``missing``, ``fresh`` or ``stale``, and why."""

    stage: str
    state: str
    reasons: tuple[str, ...]
    path: Path


def status(cfg: Config, artifacts_dir: str | Path, *, verify: bool = False, cache: dict | None = None) -> list[StageStatus]:
    """Compare every registered stage's artifact with what the config declares now.

    A stage is stale when its config sections changed, an input's content changed (or
    its input is itself missing/stale and so will be remade), its schema is older, it
    cannot be read, or one of its figures or reports is missing, damaged or was made
    from another artifact.  Stages are reported in pipeline order.

    Parameters
    ----------
    verify : bool
        Also read every artifact in full and check its content hash (flipped bytes, a
        deleted or edited dataset make it stale: "damaged").
    cache : dict, optional
        Verification results by file identity (path, inode, size, mtime), reused across
        calls so that ``run`` verifies each file once.
    """
    folder = Path(artifacts_dir)
    out: list[StageStatus] = []
    current: dict[str, str | None] = {}  # stage -> content hash on disk (None if missing/unreadable)
    upstream_bad: dict[str, bool] = {}
    reg = registry()
    for stage in stage_order():
        spec = reg[stage]
        path = folder / spec.filename
        reasons: list[str] = []
        try:
            import h5py

            if not path.exists():
                raise FileNotFoundError
            with h5py.File(path, "r") as f:
                attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        except FileNotFoundError:
            current[stage] = None
            upstream_bad[stage] = True
            out.append(StageStatus(stage, "missing", ("not made yet",), path))
            continue
        except (OSError, ValueError):
            current[stage] = None
            upstream_bad[stage] = True
            out.append(StageStatus(stage, "stale", ("artifact unreadable (truncated or corrupt)",), path))
            continue
        current[stage] = str(attrs.get("content_sha256", ""))
        if verify:
            damage = _verify(path, stage, cache)
            if damage:
                current[stage] = None
                upstream_bad[stage] = True
                out.append(StageStatus(stage, "stale", (damage,), path))
                continue
        if attrs.get("stage") != stage:
            reasons.append(f"file holds stage {attrs.get('stage')!r}")
        if attrs.get("schema_version") != SCHEMA_VERSION:
            reasons.append(f"schema version {attrs.get('schema_version')} (now {SCHEMA_VERSION})")
        recorded = json.loads(attrs.get("sections_json", "{}"))
        now = stage_section_hashes(cfg, spec)
        for sec in spec.sections:
            what = f"config section [{toml_name(sec)}]" if "." not in sec else f"config value {toml_name(sec)}"
            if sec not in recorded:  # made before the stage declared it
                reasons.append(f"now also reads {what}")
            elif recorded[sec] != now[sec]:
                reasons.append(f"{what} changed")
        rec_inputs = {d["stage"]: d["content_sha256"] for d in json.loads(attrs.get("inputs_json", "[]"))}
        for name in spec.inputs_for(cfg):
            up = reg[name].filename
            if name not in rec_inputs:
                reasons.append(f"now also reads {up}")
            elif upstream_bad.get(name):
                reasons.append(f"input {up} will be remade")
            elif current.get(name) != rec_inputs[name]:
                reasons.append(f"input {up} changed")
        # a damaged figure remakes its stage, but the artifact comes out the same (the
        # runs are deterministic), so the stages downstream stay fresh
        upstream_bad[stage] = bool(reasons)
        if not reasons:
            reasons += _outputs_reasons(folder, stage, current[stage])
        out.append(StageStatus(stage, "stale" if reasons else "fresh", tuple(reasons), path))
    return out


def _verify(path: Path, stage: str, cache: dict | None) -> str:
    """"" when ``path`` reads back with its content hash, else why it is damaged."""
    st = path.stat()
    key = (str(path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns)
    if cache is not None and key in cache:
        return cache[key]
    try:
        read_artifact(path, stage)
        why = ""
    except ArtifactError as exc:
        text = str(exc)
        why = "damaged: " + text.split(": run `")[0].replace(f"{path} ", "", 1)
    if cache is not None:
        cache[key] = why
    return why
