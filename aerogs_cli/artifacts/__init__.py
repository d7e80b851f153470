"""HDF5 artifacts: schema, atomic writes with provenance, checked reads."""

from .schema import FILENAMES, REQUIRED_ATTRS, REQUIRED_DATASETS, SCHEMA_VERSION, STAGES
from .store import Artifact, Dataset, artifact_path, command_for, read_artifact, write_artifact

__all__ = [
    "SCHEMA_VERSION",
    "STAGES",
    "FILENAMES",
    "REQUIRED_DATASETS",
    "REQUIRED_ATTRS",
    "Artifact",
    "Dataset",
    "artifact_path",
    "command_for",
    "read_artifact",
    "write_artifact",
]
