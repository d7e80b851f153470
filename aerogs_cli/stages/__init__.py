"""Stage declarations: each module turns one library result into one artifact.

Importing this package registers every stage in :data:`aerogs_cli.pipeline.REGISTRY`.
"""

# in pipeline order: the registration order is the pipeline's
from . import sample, elbow, cluster, bound, tune, validate, simulate  # noqa: F401, I001

__all__ = ["sample", "elbow", "cluster", "bound", "tune", "validate", "simulate"]
