"""Validated, frozen configuration models, loading and hashing.

A config file is TOML.  Each top-level table is one section; every section is a frozen
pydantic model that rejects unknown keys.  Defaults are the values of the paper setup
(Table 1, Table 2 and section 4.1) plus the project's documented choices.

* :mod:`.types`: the value types (strict numbers, bounded ranges) and the section base;
* :mod:`.plant`, :mod:`.airframe`, :mod:`.offline`, :mod:`.flight`, :mod:`.execution`: the section models;
* :mod:`.root`: :class:`Config`, the whole file, and its cross-section checks;
* :mod:`.messages`: validation errors as one line naming the TOML field;
* :mod:`.loading`: :func:`load_config`;
* :mod:`.hashing`: canonical JSON and section hashes.
"""

from .types import Coord, Flag, Jobs, Length, Mass, NonNeg, Pos, Real, Seconds, Section, Seed, Whole
from .plant import EnvelopeConfig, HALF_PI, JointRange, ModelConfig
from .airframe import AirframeConfig, RotorConfig
from .offline import BoundConfig, ClusterConfig, ElbowConfig, Gain, GainBounds, SampleConfig, SchedulerConfig, TuneConfig, Weight
from .flight import (
    ControllerName, Duration, Force, HoldRef, PayloadEvent, Reference, ScenarioConfig, SimulateConfig, SineRef,
    ValidateConfig, WaypointsRef,
)
from .execution import ExecutionConfig
from .root import Config, arm_joint_count, sample_count
from .messages import MOVED_KEYS, toml_name, validation_message
from .loading import load_config
from .hashing import config_to_json, section_hash

__all__ = [
    "Real", "Whole", "Flag", "Pos", "NonNeg", "Seed", "Jobs", "Mass", "Length", "Coord", "Seconds", "Section",
    "ModelConfig", "AirframeConfig", "RotorConfig", "HALF_PI", "JointRange", "EnvelopeConfig", "SampleConfig", "ElbowConfig", "ClusterConfig", "BoundConfig",
    "Weight", "SchedulerConfig", "Gain", "GainBounds", "TuneConfig", "Duration", "HoldRef", "SineRef", "WaypointsRef",
    "Reference", "PayloadEvent", "ScenarioConfig", "Force", "ControllerName", "SimulateConfig",
    "ValidateConfig", "ExecutionConfig", "Config", "sample_count", "arm_joint_count", "MOVED_KEYS", "validation_message",
    "toml_name", "load_config", "config_to_json", "section_hash",
]
