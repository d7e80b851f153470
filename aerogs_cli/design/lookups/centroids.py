"""``centroids`` (paper): the ``k`` nearest schedule centroids of the clusters."""

from .base import LookupKind, register

CENTROIDS = register(LookupKind("centroids", "centroids", tuple(range(12)), doc="the k nearest schedule centroids (paper)"))
