"""The whole configuration (one attribute per TOML table) and its cross-section checks."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

from .airframe import AirframeConfig
from .execution import ExecutionConfig
from .flight import ScenarioConfig, SimulateConfig, ValidateConfig
from .offline import BoundConfig, ClusterConfig, ElbowConfig, SampleConfig, SchedulerConfig, TuneConfig
from .plant import EnvelopeConfig, ModelConfig
from .types import Section

__all__ = ["Config", "sample_count", "arm_joint_count"]


# --------------------------------------------------------------------------------------
# root model, loading and hashing
# --------------------------------------------------------------------------------------


class Config(Section):
    """The whole validated configuration: one attribute per TOML table."""

    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)

    model: ModelConfig = ModelConfig()
    airframe: AirframeConfig = AirframeConfig()
    envelope: EnvelopeConfig = EnvelopeConfig()
    sample: SampleConfig = SampleConfig()
    elbow: ElbowConfig = ElbowConfig()
    cluster: ClusterConfig = ClusterConfig()
    bound: BoundConfig = BoundConfig()
    scheduler: SchedulerConfig = SchedulerConfig()
    tune: TuneConfig = TuneConfig()
    # TOML table [validate]; the attribute is ``validation`` (pydantic's BaseModel has a ``validate``)
    validation: ValidateConfig = Field(default=ValidateConfig(), alias="validate")
    simulate: SimulateConfig = SimulateConfig()
    scenario: ScenarioConfig = ScenarioConfig()
    execution: ExecutionConfig = ExecutionConfig()

    @model_validator(mode="after")
    def _consistent(self):
        # checks across sections (each message starts with the field it names)
        m = arm_joint_count(self)
        n = sample_count(self.sample, m) if m is not None else None
        how = "joint_grid^2" if m == 2 else f"joint_grid^{m}" if m is not None and m < 3 else "joint_points"
        if n is not None and self.elbow.k_max > n:
            raise ValueError(f"elbow.k_max: {self.elbow.k_max} is more than the {n} samples of [sample]"
                             f" ({how} x payloads, x n_velocities for vector sampling)")  # fmt: skip
        if n is not None and self.cluster.k != "elbow" and self.cluster.k > n:
            raise ValueError(f"cluster.k: {self.cluster.k} is more than the {n} samples of [sample]")
        k = self.elbow.k_min if self.cluster.k == "elbow" else self.cluster.k
        if self.scheduler.k_neighbors > k:
            raise ValueError(f"scheduler.k_neighbors: {self.scheduler.k_neighbors} is more than the {k} clusters"
                             f" (the online law blends the nearest k_neighbors): set [scheduler] k_neighbors = {k}"
                             " or fewer")  # fmt: skip
        period = 1.0 / self.simulate.control_rate
        for name, d in (("scenario.duration", self.scenario.duration), ("validate.mc_duration", self.validation.mc_duration)):
            if d < 2 * period:
                raise ValueError(f"{name}: {d:g} s is shorter than two control periods (2 / simulate.control_rate = {2 * period:g} s)")
        return self


def arm_joint_count(cfg: Config) -> int | None:
    """Arm joints of the config's airframe when the config alone says (2 for the paper's, the
    length of ``airframe.joints`` when given), else None (the URDF decides)."""
    if cfg.airframe.kind == "paper":
        return 2
    return None if cfg.airframe.joints is None else len(cfg.airframe.joints)


def sample_count(s: SampleConfig, m: int = 2) -> int:
    """Samples of the ``sample`` grid for ``m`` arm joints (before invalid ones are dropped):
    ``joint_grid^m`` joint points for ``m <= 2``, ``joint_points`` for more."""
    payloads = sum(1 if m == 0.0 else len(s.dimensions) for m in s.masses)
    joints = s.joint_grid**m if m <= 2 else s.joint_points
    return joints * payloads * (s.n_velocities if s.velocity == "vectors" else 1)
