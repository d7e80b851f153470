"""Validation errors as one line a user reads: the TOML name of the field, what is wrong,
and a hint where a key moved or is misspelt."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError

from ..errors import shorten
from .root import Config

__all__ = ["MOVED_KEYS", "validation_message", "toml_name"]


#: pydantic's names of union members in an error location (not TOML keys)
_UNION_TAGS = {"hold", "sine", "waypoints"}


def _where(loc) -> str:
    """A pydantic error location as the dotted TOML key (``tune.kp_bounds[1]``)."""
    parts: list[str] = []
    for p in loc:
        if isinstance(p, int):
            if parts:
                parts[-1] += f"[{p}]"
        elif p in _UNION_TAGS or "[" in p or "-" in p:
            continue
        else:
            parts.append(p)
    return toml_name(".".join(parts))


def _describe(value) -> str:
    if isinstance(value, str):
        return f"{value!r} (a quoted string)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


#: Keys that moved or were replaced in aerogs 0.2: ``(section, key) -> hint``.
MOVED_KEYS = {
    ("sample", "joint_low"): "moved to [envelope] joint_low",
    ("sample", "joint_high"): "moved to [envelope] joint_high",
    ("sample", "max_z_rate"): "moved to [envelope] z_rate",
    ("sample", "max_attitude_rate"): "moved to [envelope] body_rate",
    ("sample", "max_joint_rate"): "moved to [envelope] joint_rate",
    ("bound", "coverage_samples"): "replaced by the calibration: [bound] calibration_batch, calibration_max",
    ("bound", "coverage_seed"): "replaced by [bound] calibration_seed",
    ("validate", "coverage_samples"): "renamed [validate] envelope_samples",
    ("validate", "coverage_seed"): "renamed [validate] envelope_seed",
    ("validate", "max_coverage_exceed"): "replaced by [validate] min_envelope_coverage",
}


def _model_at(loc):
    """The pydantic model a location's last key belongs to (a section, or a table nested in
    one such as ``airframe.rotors[0]``), or None."""
    import typing

    model = Config
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        name = "validation" if model is Config and part == "validate" else part
        field = getattr(model, "model_fields", {}).get(name)
        if field is None:
            return None
        ann = field.annotation
        while not hasattr(ann, "model_fields"):  # tuple[RotorConfig, ...], Optional[...]
            args = [a for a in typing.get_args(ann) if a is not Ellipsis and a is not type(None)]
            if not args:
                return None
            ann = args[0]
        model = ann
    return model


def _suggest(loc) -> str:
    """`` (did you mean x?)`` for a misspelt key of a section or of a table in one, or
    where a moved key went."""
    import difflib

    if len(loc) < 2 or not isinstance(loc[-1], str):
        return ""
    moved = MOVED_KEYS.get((str(loc[0]), loc[1])) if len(loc) == 2 else None
    if moved:
        return f" ({moved})"
    names = list(getattr(_model_at(loc), "model_fields", {}))
    close = difflib.get_close_matches(loc[-1], names, n=1)
    return f" (did you mean {close[0]}?)" if close else ""


def _message(e: dict) -> str:
    """One validation error as ``field: problem, got value``."""
    kind, loc, msg, value = e["type"], e["loc"], e["msg"], e.get("input")
    where = _where(loc)
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    scalar = not isinstance(value, (dict, list, tuple))
    if kind == "extra_forbidden":
        keys = list(Config.model_fields) + ["validate"]
        if len(loc) == 1:
            return f"{where}: unknown section (sections: {', '.join(k for k in keys if k != 'validation')})"
        return f"{where}: unknown key{_suggest(loc)}"
    if kind == "int_type":
        msg = "must be a whole number (no quotes, no decimal point)"
    elif kind == "float_type":
        msg = "must be a number (no quotes)"
    elif kind == "bool_type":
        msg = "must be true or false (no quotes)"
    elif kind == "finite_number":
        msg = "must be a finite number (not inf or nan)"
    else:
        msg = msg.replace("Input should be", "must be")
    if kind.endswith("_type") or kind in {"finite_number", "literal_error"} or kind.startswith(("greater", "less")):
        if scalar:
            msg += f", got {_describe(value)}"
    if not where:  # a check across sections: the message names its field
        return msg
    return f"{where}: {msg}"


def validation_message(err: ValidationError) -> str:
    """The first error of a validation as one line in TOML terms (``tune.population: ...``);
    an over-long value or key is cut (:func:`~aerogs_cli.core.errors.shorten`)."""
    errors = err.errors()
    # a misspelt key first: it explains the "Field required" of the key it was meant to be
    errors = sorted(errors, key=lambda e: e["type"] != "extra_forbidden")
    extra = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return shorten(_message(errors[0])) + extra


def _format_error(path: Path, err: ValidationError) -> str:
    return f"invalid config {path}: {validation_message(err)}"




def toml_name(name: str) -> str:
    """The TOML spelling of a section or dotted field (``validation`` is ``[validate]``)."""
    head, dot, rest = name.partition(".")
    return ("validate" if head == "validation" else head) + dot + rest
