"""Stage declarations: each module turns one library result into one artifact.

Importing this package registers every stage in :data:`aerogs_cli.pipeline.REGISTRY`.
"""

# the pipeline's order comes from the declared inputs (aerogs_cli.pipeline.stage_order),
# not from this import order
from . import bound, cluster, elbow, sample, simulate, tune, validate  # noqa: F401

__all__ = ["sample", "elbow", "cluster", "bound", "tune", "validate", "simulate"]
