"""Online control: the cluster scheduler and the controllers."""

from .scheduler import Neighbours, ScheduleLookup

__all__ = ["ScheduleLookup", "Neighbours"]
