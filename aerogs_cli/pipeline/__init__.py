"""Running stages: declarations, order, inputs, provenance, locking, staleness.

* :mod:`.spec`: a stage's declaration (:class:`StageSpec`), the :class:`Context` its
  builder reads through, the registry and :func:`stage_order`;
* :mod:`.contract`: the config paths a stage declares and the read-only view of them;
* :mod:`.lock`: the artifacts folder and its lock;
* :mod:`.outputs`: figures and reports, written atomically and recorded with hashes;
* :mod:`.run`: :func:`run_stage` executes one stage under the folder's lock and writes
  its artifact atomically;
* :mod:`.status`: :func:`status` compares what the config declares now with what each
  artifact recorded when it was made (DVC-style: content hashes, and the reason a stage
  is stale).
"""

from .lock import artifacts_lock, default_artifacts_dir, lock_holder
from .outputs import outputs_record
from .run import StageResult, check_engine, engine_stages, run_stage
from .spec import REGISTRY, Context, StageOutput, StageSpec, register, registry, stage_order
from .status import StageStatus, status

__all__ = [
    "StageSpec",
    "StageOutput",
    "Context",
    "StageResult",
    "StageStatus",
    "REGISTRY",
    "register",
    "registry",
    "stage_order",
    "default_artifacts_dir",
    "run_stage",
    "status",
    "artifacts_lock",
    "lock_holder",
    "outputs_record",
    "engine_stages",
    "check_engine",
]
