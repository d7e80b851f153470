"""What the C runtime needs of an airframe: its model tables and its actuation constants.

The paper airframe keeps its generated fast path (no tables). A URDF airframe gives its
Pinocchio free-flyer model (rotor joints locked) to :func:`tables_from_pinocchio`, with the
grasp frame as the payload frame and its arm joints mapped to ``q[4:]`` by name; its rotor
table gives the allocation ``A`` (4 x r) and its minimum-norm inverse.

The C law flies ``q = [z, phi, theta, psi, j_1 .. j_(n-4)]`` (any number of arm joints, a
compile-time size) and one thrust range and one joint-torque limit for all rotors and
joints: an airframe outside that is refused with one line naming what differs (its Python
engine flies it).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .model_tables import ModelTables, tables_from_pinocchio

__all__ = ["airframe_model_tables", "airframe_actuation"]


def _kind(af) -> str:
    return getattr(af, "kind", "paper") if af is not None else "paper"


def airframe_model_tables(af) -> ModelTables | None:
    """The model tables of an airframe; None for the paper airframe (generated dynamics).

    Parameters
    ----------
    af : Airframe or ModelConfig
        A ``ModelConfig`` or a ``kind == "paper"`` airframe means the paper's.

    Raises
    ------
    InputError
        An airframe kind without tables.
    """
    kind = _kind(af)
    if kind == "paper":
        return None
    if kind != "urdf":
        raise InputError(f"no model tables for a {kind!r} airframe")
    import pinocchio as pin

    af.set_payload(np.zeros(4))  # the tables hold the empty vehicle; the C code adds the payload
    ff, _ = af.free_flyer()
    model = pin.Model(ff)
    cfg = af.config
    fid = model.getFrameId(cfg.grasp_frame)
    frame = model.frames[fid]
    placement = frame.placement * pin.SE3(np.eye(3), np.asarray(cfg.grasp_offset, float))
    # q index of every table joint: the held root, then the arm joints by name
    order = {name: 4 + i for i, name in enumerate(af.arm_joints)}
    names = [model.names[j] for j in range(2, model.njoints)]
    missing = [nm for nm in names if nm not in order]
    if missing:
        raise InputError(f"airframe joints {missing} are neither arm joints nor locked")
    q_index = [0, 3, 2, 1] + [order[nm] for nm in names]
    return tables_from_pinocchio(model, payload_joint=int(frame.parentJoint), payload_placement=placement,
                                 q_index=q_index)  # fmt: skip


def _one(values, what: str) -> float:
    v = np.asarray(values, float).ravel()
    if v.size == 0 or np.any(v != v[0]):
        raise InputError(f"the compiled law takes one {what} for all, this airframe has {np.unique(v).tolist()}")
    return float(v[0])


def airframe_actuation(af) -> dict:
    """``alloc``, ``alloc_inv``, ``thrust_min``, ``thrust_max``, ``joint_torque_max`` of a URDF
    airframe, and ``joint_torque_limits`` (one per arm joint) when the joints' limits differ.

    Raises
    ------
    InputError
        No arm joint, more than 8 rotors, or thrust limits that differ between rotors.
    """
    if af.n < 5:
        raise InputError(f"the compiled engine flies airframes with at least one arm joint, this one has {af.n - 4} "
                         "(set simulate.engine = \"python\")")  # fmt: skip
    rot = af.rotors
    if rot.count > 8:
        raise InputError(f"the compiled engine flies at most 8 rotors, this airframe has {rot.count}")
    lim = np.asarray(af.joint_torque_max, float).ravel()
    lim = np.full(af.n - 4, lim[0]) if lim.size == 1 else lim
    if lim.size != af.n - 4:
        raise InputError(f"one joint torque limit per arm joint ({af.n - 4}), this airframe has {lim.size}")
    if np.any(lim <= 0) or not np.all(np.isfinite(lim)):
        raise InputError(f"joint torque limits must be positive and finite, this airframe has {lim.tolist()}")
    same = bool(np.all(lim == lim[0]))
    return dict(alloc=np.array(rot.allocation_matrix(), float), alloc_inv=np.array(rot.allocation_pinv(), float),
                thrust_min=_one(rot.thrust_min, "thrust_min"), thrust_max=_one(rot.thrust_max, "thrust_max"),
                joint_torque_max=float(lim.max()), joint_torque_limits=None if same else lim)  # fmt: skip
