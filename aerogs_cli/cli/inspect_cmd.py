"""``aerogs inspect FILE`` and ``aerogs config``: look at artifacts and configs."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import h5py
import numpy as np
import typer
from rich.table import Table

from ..artifacts import STAGES, read_artifact
from ..core.config import load_config
from ..core.errors import ArtifactError
from ..core.toml_writer import config_to_toml
from .common import ConfigOpt, DEFAULT_CONFIG, console, handle_errors

_SKIP = {"config_json"}


def _stage_of(path: Path) -> str:
    if not path.exists():
        raise ArtifactError(f"{path} not found")
    try:
        with h5py.File(path, "r") as f:
            stage = f.attrs.get("stage")
    except OSError:
        raise ArtifactError(f"{path} is truncated or corrupt (not a readable HDF5 file)") from None
    stage = stage.decode() if isinstance(stage, bytes) else stage
    if stage not in STAGES:
        raise ArtifactError(f"{path} is not an aerogs artifact (no stage attribute)")
    return stage


def register(app: typer.Typer) -> None:
    @app.command()
    @handle_errors
    def inspect(
        file: Annotated[Path, typer.Argument(help="An artifact (.h5).")],
        config_json: Annotated[bool, typer.Option("--config-json", help="Also print the recorded config.")] = False,
    ) -> None:
        """Print an artifact's stage, provenance and every dataset (shape, dtype, units)."""
        art = read_artifact(file, _stage_of(file))
        meta = Table(title=f"{file} — stage '{art.stage}'", show_header=False, title_justify="left")
        meta.add_column(style="bold")
        meta.add_column(overflow="fold")
        for key in sorted(art.attrs):
            if key in _SKIP:
                continue
            value = art.attrs[key]
            if isinstance(value, np.ndarray):
                value = np.array2string(value, precision=4, max_line_width=100)
            meta.add_row(key, str(value))
        console.print(meta)
        data = Table(title="datasets", title_justify="left")
        for col in ("name", "shape", "dtype", "units", "description"):
            data.add_column(col, overflow="fold")
        for name in sorted(art.data):
            arr = art.data[name]
            data.add_row(name, str(arr.shape), str(arr.dtype), art.units.get(name, ""), art.descriptions.get(name, ""))
        console.print(data)
        if config_json:
            console.print_json(art.attrs.get("config_json", "{}"))

    @app.command("config")
    @handle_errors
    def show_config(
        config: ConfigOpt = DEFAULT_CONFIG,
        as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of TOML.")] = False,
    ) -> None:
        """Print the validated config with every default filled in, as TOML that loads back to it."""
        cfg = load_config(config)
        if as_json:
            sys.stdout.write(json.dumps(cfg.model_dump(mode="json", by_alias=True), indent=2) + "\n")
        else:
            sys.stdout.write(config_to_toml(cfg))
