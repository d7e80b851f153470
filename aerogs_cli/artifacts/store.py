"""Reading and writing stage artifacts (HDF5).

Writes are atomic: the file is built in memory, written under a temporary name in the
target folder, fsynced, then moved over the final name with :func:`os.replace`, so a
crash never leaves a half-written artifact under the final name, and a failed write (a
full disk) removes its temporary file and raises :class:`~aerogs_cli.core.errors.StorageError`
naming the artifact.

Every artifact carries provenance as root attributes: schema version, stage, aerogs
version, UTC time, the validated config (JSON) and its SHA-256, the hash of the config
sections the stage depends on (and which of them its builder read), each input
artifact's path and content hash, the seed, and the elapsed time.  ``content_sha256`` hashes the datasets and the stage's own
attributes, not the volatile provenance (time, elapsed), so the same config gives the
same content hash on every run.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .._version import __version__
from ..core.errors import ArtifactError, StorageError, os_error_message
from .schema import FILENAMES, REQUIRED_ATTRS, REQUIRED_DATASETS, SCHEMA_VERSION, STAGES

__all__ = ["Dataset", "Artifact", "write_artifact", "read_artifact", "artifact_path", "command_for", "write_all"]

#: Root attributes that describe the run rather than the result.
PROVENANCE_KEYS = (
    "schema_version",
    "stage",
    "aerogs_version",
    "created_utc",
    "config_json",
    "config_path",
    "config_sha256",
    "stage_config_sha256",
    "inputs_json",
    "seed",
    "elapsed_s",
    "content_sha256",
    "sections_json",
    "config_reads_json",
    "volatile_attrs",
)


@dataclass(frozen=True)
class Dataset:
    """An array to store, with its units and a one-line description.

    ``volatile`` marks data that differ between identical runs (wall-clock timings):
    stored, but left out of the content hash.
    """

    data: Any
    units: str
    description: str
    volatile: bool = False


@dataclass
class Artifact:
    """An artifact read into memory.

    Attributes
    ----------
    path : Path
    stage : str
    data : dict of str to numpy.ndarray
        Every dataset, keyed by its full HDF5 path without the leading slash
        (``"coverage/exceeded_m"``).
    attrs : dict
        Root attributes (stage attributes and provenance).
    units : dict of str to str
    """

    path: Path
    stage: str
    data: dict[str, np.ndarray]
    attrs: dict[str, Any]
    units: dict[str, str] = field(default_factory=dict)
    descriptions: dict[str, str] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @property
    def content_sha256(self) -> str:
        return str(self.attrs["content_sha256"])

    @property
    def inputs(self) -> list[dict]:
        return json.loads(self.attrs.get("inputs_json", "[]"))


#: What a hint names when the config a command needs is not known (a plain word: a
#: shell runs it as a missing file, exit 2, never as a redirection).
PLACEHOLDER_CONFIG = "CONFIG.toml"


def command_for(stage: str) -> str:
    """The command that (re)makes a stage's artifact."""
    return f"aerogs {stage}"


def artifact_path(folder: str | Path, stage: str) -> Path:
    return Path(folder) / FILENAMES[stage]


def _attr_value(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        arr = np.asarray(value)
        if arr.dtype.kind in "US":
            return np.asarray([str(v) for v in value], dtype=h5py.string_dtype())
        return arr
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    if isinstance(value, (bool, np.bool_)):
        return np.bool_(value)
    return value


def _read_attr(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray) and value.dtype.kind == "O":
        return [v.decode() if isinstance(v, bytes) else v for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _content_hash(datasets: dict[str, Any], attrs: dict[str, Any]) -> str:
    """SHA-256 over every dataset (name, dtype, shape, bytes) and the stage attributes."""
    h = hashlib.sha256()
    for name in sorted(datasets):
        ds = datasets[name]
        arr = np.ascontiguousarray(ds.data if isinstance(ds, Dataset) else ds)
        h.update(name.encode())
        h.update(str(arr.dtype).encode())
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    h.update(json.dumps({k: _jsonable(v) for k, v in sorted(attrs.items())}, sort_keys=True).encode())
    return h.hexdigest()


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def write_artifact(
    path: str | Path,
    stage: str,
    datasets: dict[str, Dataset],
    attrs: dict[str, Any],
    provenance: dict[str, Any],
    volatile_attrs: tuple[str, ...] = (),
) -> str:
    """Write one stage's artifact atomically.

    Parameters
    ----------
    path : path-like
        Final file name.
    stage : str
        One of :data:`STAGES`.
    datasets : dict of str to Dataset
        Names may contain ``/`` to place a dataset in a group.
    attrs : dict
        The stage's own root attributes (part of the content hash).
    provenance : dict
        ``config_json``, ``config_path`` (the file it was read from, absolute; "" if
        none: not hashed, it only names the file in hints), ``config_sha256``, ``stage_config_sha256``, ``sections`` (hash of
        each config section or value the stage declares), ``config_reads`` (those of its
        declared sections, values and ignored fields its builder read), ``inputs`` (list
        of dicts with ``stage``, ``path``, ``content_sha256``), ``seed``, ``elapsed_s``.
    volatile_attrs : tuple of str
        Stage attributes that differ between identical runs (left out of the hash).

    Returns
    -------
    str
        The content hash written as ``content_sha256``.
    """
    if stage not in STAGES:
        raise ValueError(f"unknown stage {stage!r}")
    missing = [n for n in REQUIRED_DATASETS[stage] if n not in datasets]
    missing += [n for n in REQUIRED_ATTRS[stage] if n not in attrs]
    if missing:
        raise ValueError(f"{stage} artifact lacks required entries: {missing}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # hash the attributes as they will read back, so that a reader can verify it
    hashed = {n: d for n, d in datasets.items() if not d.volatile}
    stable = {k: _read_attr(_attr_value(v)) for k, v in attrs.items() if k not in volatile_attrs}
    content = _content_hash(hashed, stable)
    for stale in path.parent.glob(f".{path.name}.*.tmp"):
        stale.unlink(missing_ok=True)  # left by a killed writer (the folder lock is held)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "write", path)) from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; artifacts are ordinary files
        # HDF5 builds the file in memory and the bytes are written here: HDF5 never sees a
        # failed write (on a full disk it would print a traceback per object it could not
        # flush, and crash at exit closing a file it could not close)
        image = _hdf5_image(tmp, stage, datasets, attrs, provenance, volatile_attrs, content)
        write_all(fd, image)
        os.fsync(fd)
        os.close(fd)
        fd = -1
        os.replace(tmp, path)
    except OSError as exc:
        _discard(fd, tmp)
        raise StorageError(os_error_message(exc, "write", path)) from None
    except BaseException:
        _discard(fd, tmp)
        raise
    return content


def write_all(fd: int, data: bytes) -> None:
    """Write every byte of ``data`` to the file descriptor ``fd`` (OSError on failure)."""
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _discard(fd: int, tmp: str) -> None:
    """Close and remove a temporary file after a failed write (never raises)."""
    if fd >= 0:
        try:
            os.close(fd)
        except OSError:
            pass
    try:
        os.unlink(tmp)
    except OSError:
        pass


def _hdf5_image(name: str, stage: str, datasets: dict[str, Dataset], attrs: dict[str, Any], provenance: dict[str, Any],
                volatile_attrs: tuple[str, ...], content: str) -> bytes:  # fmt: skip
    """The bytes of the artifact's HDF5 file, built in memory (HDF5's core driver)."""
    with h5py.File(name, "w", driver="core", backing_store=False) as f:
        for dname, ds in datasets.items():
            arr = np.asarray(ds.data)
            kw = {"compression": "gzip", "compression_opts": 1} if arr.size > 4096 else {}
            d = f.create_dataset(dname, data=arr, **kw)
            d.attrs["units"] = ds.units
            d.attrs["description"] = ds.description
            if ds.volatile:
                d.attrs["volatile"] = True
        for key, value in attrs.items():
            f.attrs[key] = _attr_value(value)
        f.attrs["schema_version"] = SCHEMA_VERSION
        f.attrs["stage"] = stage
        f.attrs["aerogs_version"] = __version__
        f.attrs["created_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        f.attrs["config_json"] = provenance.get("config_json", "{}")
        f.attrs["config_path"] = str(provenance.get("config_path") or "")
        f.attrs["config_sha256"] = provenance.get("config_sha256", "")
        f.attrs["stage_config_sha256"] = provenance.get("stage_config_sha256", "")
        f.attrs["inputs_json"] = json.dumps(provenance.get("inputs", []), sort_keys=True)
        f.attrs["seed"] = int(provenance.get("seed", -1))
        f.attrs["elapsed_s"] = float(provenance.get("elapsed_s", 0.0))
        f.attrs["sections_json"] = json.dumps(provenance.get("sections", {}), sort_keys=True)
        f.attrs["config_reads_json"] = json.dumps(sorted(provenance.get("config_reads", [])))
        f.attrs["volatile_attrs"] = json.dumps(list(volatile_attrs))
        f.attrs["content_sha256"] = content
        f.flush()
        return f.id.get_file_image()


def read_artifact(path: str | Path, stage: str, config_hint: str = "") -> Artifact:
    """Read and check one stage's artifact.

    Raises
    ------
    ArtifactError
        Missing, truncated or corrupt file, wrong stage, other schema version, or a
        required dataset or attribute absent.  The one-line message names the file and
        the command that makes it (``config_hint``: its `` -c CONFIG --artifacts DIR``
        part; default: a placeholder config and the file's folder).
    """
    path = Path(path)
    # a complete command: without the caller's ``-c ... --artifacts ...``, a placeholder
    # config the user must fill (never the default config, which is another design's)
    hint = config_hint or f" -c {PLACEHOLDER_CONFIG} --artifacts {path.parent}"
    remake = f"run `{command_for(stage)}{hint}`"
    if not path.exists():
        raise ArtifactError(f"{path} not found: {remake} first")
    try:
        with h5py.File(path, "r") as f:
            attrs = {k: _read_attr(v) for k, v in f.attrs.items()}
            found = attrs.get("stage")
            if found != stage:
                raise ArtifactError(
                    f"{path} is a {found or 'non-aerogs'} artifact, expected stage '{stage}': {remake}"
                )
            version = attrs.get("schema_version")
            if version != SCHEMA_VERSION:
                raise ArtifactError(
                    f"{path} has schema version {version}, this aerogs reads {SCHEMA_VERSION}: {remake}"
                )
            data: dict[str, np.ndarray] = {}
            units: dict[str, str] = {}
            descr: dict[str, str] = {}
            volatile: set[str] = set()

            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    data[name] = obj[()]
                    units[name] = _read_attr(obj.attrs.get("units", ""))
                    descr[name] = _read_attr(obj.attrs.get("description", ""))
                    if obj.attrs.get("volatile", False):
                        volatile.add(name)

            f.visititems(visit)
    except ArtifactError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        reason = str(exc).split("\n")[0] or type(exc).__name__
        raise ArtifactError(f"{path} is truncated or corrupt ({reason}): {remake}") from None
    missing = [n for n in REQUIRED_DATASETS[stage] if n not in data]
    missing += [n for n in REQUIRED_ATTRS[stage] if n not in attrs]
    if missing:
        raise ArtifactError(f"{path} lacks {', '.join(missing)}: {remake}")
    skip = set(PROVENANCE_KEYS) | set(json.loads(attrs.get("volatile_attrs", "[]")))
    stage_attrs = {k: v for k, v in attrs.items() if k not in skip}
    hashed = {n: a for n, a in data.items() if n not in volatile}
    if _content_hash(hashed, stage_attrs) != attrs.get("content_sha256"):
        raise ArtifactError(f"{path} was modified after it was written (content hash mismatch): {remake}")
    return Artifact(path=path, stage=stage, data=data, attrs=attrs, units=units, descriptions=descr)
