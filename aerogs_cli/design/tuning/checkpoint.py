"""Checkpoints of finished cluster chunks, so a killed ``tune`` resumes without redoing them.

A chunk's result is written atomically (temporary file, then :func:`os.replace`) as
``<folder>/chunk-<first>-<last>.npz`` under a folder named by a key that hashes
everything the result depends on (the tune config, the bounds and clusters content,
the cluster indices).  A checkpoint of another key is never read.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["Checkpoints"]


class Checkpoints:
    """Chunk results under ``root / key``; ``root=None`` disables checkpointing."""

    def __init__(self, root: Path | None, key: str):
        self.folder = None if root is None else Path(root) / f"tune-{key}"

    def _path(self, idx: np.ndarray) -> Path:
        return self.folder / f"chunk-{int(idx[0]):05d}-{int(idx[-1]):05d}.npz"

    def load(self, idx: np.ndarray) -> dict[str, np.ndarray] | None:
        if self.folder is None:
            return None
        path = self._path(idx)
        if not path.exists():
            return None
        try:
            with np.load(path) as f:
                data = {k: f[k] for k in f.files}
        except Exception:  # noqa: BLE001 - any damage (bad zip, CRC, truncation) means recompute
            return None
        if not np.array_equal(data.get("clusters"), idx):
            return None
        return data

    def save(self, idx: np.ndarray, arrays: dict[str, np.ndarray]) -> None:
        if self.folder is None:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.folder, suffix=".tmp")
        os.close(fd)
        try:
            with open(tmp, "wb") as fh:
                np.savez(fh, clusters=idx, **arrays)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self._path(idx))
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)

    def clear(self) -> None:
        if self.folder is not None and self.folder.exists():
            shutil.rmtree(self.folder, ignore_errors=True)
