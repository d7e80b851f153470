"""A config as canonical JSON and the hashes of its sections (what a stage's artifact records)."""

from __future__ import annotations

import hashlib
import json

from pydantic import BaseModel

from .root import Config

__all__ = ["config_to_json", "section_hash"]


def config_to_json(cfg: BaseModel) -> str:
    """Canonical JSON of a config or section (sorted keys, no spaces)."""
    return json.dumps(cfg.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))


def _lookup(cfg: Config, name: str, ignore: tuple[str, ...] = ()):
    obj = cfg
    for part in name.split("."):
        obj = getattr(obj, part)
    if not isinstance(obj, BaseModel):
        return obj
    data = obj.model_dump(mode="json")
    for field in ignore:
        sec, _, key = field.rpartition(".")
        if sec == name:
            data.pop(key, None)
    return data


def section_hash(cfg: Config, sections: tuple[str, ...], ignore: tuple[str, ...] = ()) -> str:
    """SHA-256 of the canonical JSON of the named sections or fields of ``cfg``.

    A name is a section (``"sample"``) or a dotted field (``"bound.bias"``), so that a
    stage can depend on exactly the values it reads; ``ignore`` drops fields of those
    sections that do not change results (``"tune.n_jobs"``).
    """
    payload = {name: _lookup(cfg, name, ignore) for name in sections}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()
