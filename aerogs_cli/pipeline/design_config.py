"""Does a config given now describe a design folder?  (``aerogs export -c CONFIG``)

A design defines its flight code by itself (:mod:`aerogs_cli.design.check`); a command
that also takes a config may use it only to *name* the folder.  :func:`config_differences`
says where the config differs from what the design's artifacts recorded, in exactly the
sections and values each of their stages depends on (the comparison ``aerogs status``
makes, with each stage's ignored fields left out), so that such a command refuses a
config that is not the design's instead of mixing the two.
"""

from __future__ import annotations

import json

from ..core.config import Config, toml_name
from ..core.errors import InputError

__all__ = ["config_differences", "refuse_other_config"]


def _flat(value, prefix: str) -> dict[str, object]:
    if isinstance(value, dict):
        out: dict[str, object] = {}
        for k, v in value.items():
            out.update(_flat(v, f"{prefix}.{k}"))
        return out
    return {prefix: value}


def _at(data: dict, dotted: str):
    for part in dotted.split("."):
        data = data.get(part, {}) if isinstance(data, dict) else {}
    return data


def config_differences(cfg: Config, design) -> list[str]:
    """``"model.link2_mass = 0.9 (design: 0.5)"`` for each value of ``cfg`` that differs
    from the design's record in a section or value one of its artifacts depends on."""
    from .spec import registry, stage_section_hashes

    reg = registry()
    now_data = cfg.model_dump(mode="json")
    out: list[str] = []
    for stage, art in design.artifacts.items():
        spec = reg.get(stage)
        if spec is None:
            continue
        recorded = json.loads(art.attrs.get("sections_json", "{}"))
        now = stage_section_hashes(cfg, spec)
        then_data = Config.model_validate(json.loads(art.attrs["config_json"])).model_dump(mode="json")
        for sec in spec.sections:
            if sec not in recorded or recorded[sec] == now[sec]:
                continue
            a, b = _flat(_at(now_data, sec), sec), _flat(_at(then_data, sec), sec)
            for key in sorted(set(a) | set(b)):
                if key in spec.ignore or any(key.startswith(i + ".") for i in spec.ignore):
                    continue
                if a.get(key) != b.get(key):
                    line = f"{toml_name(key)} = {json.dumps(a.get(key))} (design: {json.dumps(b.get(key))})"
                    if line not in out:
                        out.append(line)
    return out


def refuse_other_config(cfg: Config, config_path, design, command: str) -> None:
    """Raise :class:`InputError` when ``cfg`` differs from the design's record.

    ``command`` is the complete command that uses the design as it was made (for the hint).
    """
    diff = config_differences(cfg, design)
    if diff:
        shown = ", ".join(diff[:6]) + (f" and {len(diff) - 6} more" if len(diff) > 6 else "")
        raise InputError(f"{config_path} is not the config design {design.folder} was made with: {shown}; "
                         f"use the design as it was made with `{command}`")  # fmt: skip
