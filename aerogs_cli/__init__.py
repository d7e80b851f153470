"""aerogs: robust gain-scheduled control of a quadrotor with a 2-DOF arm and a varying payload.

The offline design is a pipeline of stages (sample, elbow, cluster, bound, tune,
validate, simulate); each reads the artifacts of earlier stages and writes one HDF5
artifact.  The command-line tool ``aerogs`` is a thin layer over this library.
"""

from ._version import __version__

__all__ = ["__version__"]
