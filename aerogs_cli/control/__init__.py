"""Online control: the cluster scheduler, the controller constants and the controllers."""

from .controllers import (
    Actuated,
    Actuation,
    Command,
    ComputedTorque,
    ControlLaw,
    FlightController,
    ScheduledController,
    Step,
    schedule_vector,
)
from .design import ControllerDesign
from .scheduler import Neighbours, ScheduleLookup

__all__ = [
    "ScheduleLookup",
    "Neighbours",
    "ControllerDesign",
    "ScheduledController",
    "ComputedTorque",
    "Actuation",
    "Actuated",
    "Command",
    "ControlLaw",
    "FlightController",
    "Step",
    "schedule_vector",
]
