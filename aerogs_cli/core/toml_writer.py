"""Write a config as TOML that loads back to the same config (``aerogs config``).

The standard library reads TOML but does not write it; a config only holds numbers,
booleans, strings, arrays and small tables, so a few lines suffice.  Sections come in
the config's order, under their TOML names (``[validate]``); nested models (references,
payload events) are written as inline tables.
"""

from __future__ import annotations

import json
import math

from pydantic import BaseModel

from .config import Config, toml_name

__all__ = ["value_to_toml", "section_to_toml", "config_to_toml"]


def value_to_toml(v) -> str:
    """One value as TOML: bool, int, finite float, str, list/tuple, dict or model (inline)."""
    if isinstance(v, BaseModel):
        v = v.model_dump(mode="python")
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"a config holds finite numbers only, got {v!r}")
        return repr(v)  # shortest round-tripping form; always has '.', 'e' or both
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value_to_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {value_to_toml(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def section_to_toml(name: str, section: BaseModel) -> str:
    """``[name]`` and one ``key = value`` line per field (long arrays of tables one per line).

    An unset optional field (``None``; TOML has no null) is written as a comment, so that
    the text loads back to the same (unset) value.
    """
    lines = [f"[{toml_name(name)}]"]
    for key, value in section.model_dump(mode="python").items():
        if value is None:
            lines.append(f"# {key} is unset")
        elif isinstance(value, (list, tuple)) and value and all(isinstance(x, dict) for x in value):
            lines.append(f"{key} = [")
            lines += [f"  {value_to_toml(x)}," for x in value]
            lines.append("]")
        else:
            lines.append(f"{key} = {value_to_toml(value)}")
    return "\n".join(lines) + "\n"


def config_to_toml(cfg: Config) -> str:
    """The whole config as TOML; ``load_config`` of the text gives back ``cfg``."""
    return "\n".join(section_to_toml(name, getattr(cfg, name)) for name in Config.model_fields)
