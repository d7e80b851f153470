"""``samples``: the nearest training samples vote in the normalised schedule vector.

The first ``k`` distinct clusters among the nearest samples, each at the distance of
its nearest sample: cluster membership was decided by the dynamics, so a state's
nearest training samples know its cluster better than a centroid in schedule space.
"""

from .base import LookupKind, register

SAMPLES = register(LookupKind("samples", "samples", tuple(range(12)), doc="nearest training samples vote (schedule vector)"))
