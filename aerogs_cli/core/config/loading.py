"""Reading a config file: TOML, UTF-8, validation, one-line errors naming the file."""

from __future__ import annotations

import tomllib
from pathlib import Path

from pydantic import ValidationError

from ..errors import ConfigError
from .messages import _format_error
from .root import Config

__all__ = ["load_config"]


def load_config(path: str | Path) -> Config:
    """Read, validate and freeze a TOML config file.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        The file is missing or unreadable, is not TOML, or fails validation.  The
        message is one line naming the file, the field and the problem.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(f"config {path} is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config {path} is not valid TOML: {exc}") from None
    try:
        cfg = Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_error(path, exc)) from None
    af = cfg.airframe
    if af.urdf is not None and not Path(af.urdf).is_absolute():
        # relative to the config file; recorded absolute so a design folder reads it anywhere
        resolved = str((path.parent / af.urdf).resolve())
        cfg = cfg.model_copy(update={"airframe": af.model_copy(update={"urdf": resolved})})
    return cfg
