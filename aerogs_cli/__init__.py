"""aerogs: robust gain-scheduled control of a quadrotor with a 2-DOF arm and a varying payload.

The offline design is a pipeline of stages (sample, elbow, cluster, bound, tune,
validate, simulate); each reads the artifacts of earlier stages and writes one HDF5
artifact.  The command-line tool ``aerogs`` is a thin layer over this library.

This module is the package's front door, on the top floor (docs/architecture.md):
importing anything of ``aerogs_cli`` imports it first, and it imports every plugin
home, so that the registries (stages, controllers, formulations, bias models, lookups)
are complete before any of them is read.
"""

from ._version import __version__

# every plugin registers itself when its module is imported
from . import laws, stages  # noqa: E402,F401  (stages, controllers)
from .design import formulations, lookups  # noqa: E402,F401  (formulations, bias models, lookups)
from .flight import sil  # noqa: E402,F401  (the scheduled-c controller)

__all__ = ["__version__"]
