"""Model tables: a kinematic tree as the constant arrays the C rigid-body algorithms read.

One C path (``c/aerogs_rbd.c``: RNEA, CRBA, ABA) serves every airframe; what differs
between airframes is only these tables.  Every joint of a table has one degree of
freedom, revolute or prismatic, about an arbitrary unit axis of its own frame; fixed
joints are merged into their parent body (Pinocchio does so when it loads a URDF).

The root
--------
The project's coordinates hold the horizontal position (DESIGN section 2):
``q = [z, phi, theta, psi, joints...]`` with ``R = Rz(psi) Ry(theta) Rx(phi)``.  The tables
express this 4-coordinate root as joints too, a chain from the world::

    prismatic z (q[0]) -- revolute z (psi, q[3]) -- revolute y (theta, q[2])
        -- revolute x (phi, q[1])  [the base body]

so a table's joint order is ``[z, psi, theta, phi, ...]`` while every C function takes and
returns the project's order: ``q_index[i]`` is the coordinate of joint ``i``.  A
Pinocchio free-flyer root (or a composite root joint) is replaced by this chain; its base
body goes on the phi joint.

The payload
-----------
A solid cuboid ``[m_p, a, b, c]`` (kg, m) whose centre and axes are the frame
``payload_rotation, payload_translation`` of joint ``payload_joint``; the C code adds its
inertia ``m_p/12 diag(b^2+c^2, a^2+c^2, a^2+b^2)`` to that body at run time.

Conventions
-----------
A placement ``(R, t)`` maps a point of the joint's frame to its parent's:
``p_parent = R p + t`` (Pinocchio's ``jointPlacements``), taken at zero joint coordinate.
Inertias are Pinocchio's: mass, centre of mass and rotational inertia about the centre of
mass, in the joint's frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

__all__ = ["ModelTables", "REVOLUTE", "PRISMATIC", "EULER_ROOT", "paper_tables", "tables_from_pinocchio", "render_c"]

REVOLUTE, PRISMATIC = 0, 1
#: The held root as joints: (kind, axis, coordinate) of z, psi, theta, phi.
EULER_ROOT = (
    (PRISMATIC, (0.0, 0.0, 1.0), 0),
    (REVOLUTE, (0.0, 0.0, 1.0), 3),
    (REVOLUTE, (0.0, 1.0, 0.0), 2),
    (REVOLUTE, (1.0, 0.0, 0.0), 1),
)


@dataclass(frozen=True)
class ModelTables:
    """The constants of a kinematic tree of n one-degree-of-freedom joints.

    Attributes
    ----------
    parent : ndarray, shape (n,), int
        Parent joint of each joint (-1: the world); parents come before children.
    kind : ndarray, shape (n,), int
        ``REVOLUTE`` (0) or ``PRISMATIC`` (1).
    axis : ndarray, shape (n, 3)
        Unit joint axis in the joint's frame.
    q_index : ndarray, shape (n,), int
        Coordinate of each joint in the project's ``q`` (a permutation of ``range(n)``).
    rotation : ndarray, shape (n, 3, 3)
        Rotation of each joint frame in its parent's frame at zero coordinate.
    translation : ndarray, shape (n, 3)
        Origin of each joint frame in its parent's frame, m.
    mass : ndarray, shape (n,)
        Body mass, kg.
    com : ndarray, shape (n, 3)
        Body centre of mass in the joint frame, m.
    inertia : ndarray, shape (n, 3, 3)
        Rotational inertia about the centre of mass, joint-frame axes, kg m^2.
    gravity : ndarray, shape (3,)
        Gravity acceleration in the world frame, m/s^2 (e.g. ``[0, 0, -9.81]``).
    payload_joint : int
        Joint whose body carries the payload.
    payload_rotation : ndarray, shape (3, 3)
    payload_translation : ndarray, shape (3,)
        The payload's frame (centre and cuboid axes) in that joint's frame, m.
    names : tuple of str
        Joint names, for messages.
    """

    parent: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    q_index: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    gravity: np.ndarray
    payload_joint: int
    payload_rotation: np.ndarray
    payload_translation: np.ndarray
    names: tuple

    @property
    def n(self) -> int:
        """Degrees of freedom (joints)."""
        return len(self.parent)

    def __post_init__(self):
        n = len(self.parent)
        shapes = {
            "kind": (n,), "axis": (n, 3), "q_index": (n,), "rotation": (n, 3, 3), "translation": (n, 3),
            "mass": (n,), "com": (n, 3), "inertia": (n, 3, 3), "gravity": (3,), "payload_rotation": (3, 3),
            "payload_translation": (3,),
        }  # fmt: skip
        for name, shape in shapes.items():
            a = np.asarray(getattr(self, name))
            if a.shape != shape:
                raise InputError(f"model tables: {name} has shape {a.shape}, expected {shape}")
            if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
                raise InputError(f"model tables: {name} is not finite")
        if n == 0:
            raise InputError("model tables: no joints")
        if any(not (-1 <= int(p) < i) for i, p in enumerate(self.parent)):
            raise InputError("model tables: every parent must come before its child")
        if sorted(int(i) for i in self.q_index) != list(range(n)):
            raise InputError("model tables: q_index must be a permutation of range(n)")
        if not set(int(k) for k in self.kind) <= {REVOLUTE, PRISMATIC}:
            raise InputError("model tables: joint kinds must be revolute (0) or prismatic (1)")
        if not np.allclose(np.linalg.norm(self.axis, axis=1), 1.0, atol=1e-12):
            raise InputError("model tables: joint axes must be unit vectors")
        if np.any(np.asarray(self.mass) < 0):
            raise InputError("model tables: a body mass is negative")
        if not 0 <= int(self.payload_joint) < n:
            raise InputError(f"model tables: payload joint {self.payload_joint} is not a joint")
        if len(self.names) != n:
            raise InputError("model tables: one name per joint")

    def flat(self, dtype=float) -> dict[str, np.ndarray]:
        """The tables as contiguous C arrays (the layout of ``aerogs_model``).

        Returns
        -------
        dict
            ``parent``, ``kind``, ``q_index``, ``flags`` (int32; 1: the placement's rotation
            is exactly the identity, then also ``4 | k << 3`` if the axis is exactly
            ``+-e_k``: the C code skips or shortens those products); ``axis`` (n*3), ``rotation`` (n*9, row-major),
            ``translation`` (n*3), ``mass`` (n), ``com`` (n*3), ``inertia`` (n*6: xx, yy, zz,
            xy, xz, yz, about the joint origin, i.e. ``I_c + m (|c|^2 1 - c c^T)``, so that
            the C code does not shift it at every call), ``gravity`` (3),
            ``payload_rotation`` (9), ``payload_translation`` (3) in ``dtype``.
        """
        c, m = np.asarray(self.com, float), np.asarray(self.mass, float)
        shift = m[:, None, None] * (np.einsum("ni,ni->n", c, c)[:, None, None] * np.eye(3) - c[:, :, None] * c[:, None, :])
        I = np.asarray(self.inertia, float) + shift
        sym = np.stack([I[:, 0, 0], I[:, 1, 1], I[:, 2, 2], I[:, 0, 1], I[:, 0, 2], I[:, 1, 2]], axis=1)
        out = {name: np.ascontiguousarray(getattr(self, name), dtype=np.int32) for name in ("parent", "kind", "q_index")}
        identity = np.all(np.asarray(self.rotation) == np.eye(3), axis=(1, 2))
        ax = np.asarray(self.axis, float)
        aligned = (np.count_nonzero(ax, axis=1) == 1) & (np.abs(ax).max(axis=1) == 1.0) & identity
        flags = identity.astype(np.int32) | np.where(aligned, 4 | (np.argmax(np.abs(ax), axis=1) << 3), 0)
        out["flags"] = np.ascontiguousarray(flags, dtype=np.int32)
        reals = {
            "axis": self.axis, "rotation": self.rotation, "translation": self.translation, "mass": self.mass,
            "com": self.com, "inertia": sym, "gravity": self.gravity, "payload_rotation": self.payload_rotation,
            "payload_translation": self.payload_translation,
        }  # fmt: skip
        out.update({k: np.ascontiguousarray(np.asarray(v, float).ravel(), dtype=dtype) for k, v in reals.items()})
        return out


def _rod(mass: float, length: float) -> tuple[float, np.ndarray, np.ndarray]:
    """A thin uniform rod hanging along -z from its joint: (mass, CoM, inertia about CoM)."""
    i = mass * length**2 / 12.0
    return mass, np.array([0.0, 0.0, -length / 2.0]), np.diag([i, i, 0.0])


def paper_tables(model) -> ModelTables:
    """The paper airframe (DESIGN section 2) from its ``[model]`` constants.

    Parameters
    ----------
    model : ModelConfig
        UAV mass and principal inertia, joint-1 offset ``r0``, rod lengths and masses, g.

    Returns
    -------
    ModelTables
        Six joints ``[z, psi, theta, phi, eps1, eps2]`` (coordinates ``[0, 3, 2, 1, 4, 5]``),
        both arm joints about their frame's y, the payload at link 2's tip.
    """
    eye, zero = np.eye(3), np.zeros(3)
    bodies = [(0.0, zero, np.zeros((3, 3)))] * 3 + [(float(model.m_uav), zero, np.diag(model.inertia_uav))]
    bodies += [_rod(model.link1_mass, model.link1_length), _rod(model.link2_mass, model.link2_length)]
    kinds = [k for k, _, _ in EULER_ROOT] + [REVOLUTE, REVOLUTE]
    axes = [a for _, a, _ in EULER_ROOT] + [(0.0, 1.0, 0.0)] * 2
    return ModelTables(
        parent=np.arange(-1, 5),
        kind=np.array(kinds),
        axis=np.array(axes, float),
        q_index=np.array([0, 3, 2, 1, 4, 5]),
        rotation=np.stack([eye] * 6),
        translation=np.array([zero, zero, zero, zero, model.r0, (0.0, 0.0, -model.link1_length)], float),
        mass=np.array([b[0] for b in bodies]),
        com=np.array([b[1] for b in bodies]),
        inertia=np.array([b[2] for b in bodies]),
        gravity=np.array([0.0, 0.0, -float(model.g)]),
        payload_joint=5,
        payload_rotation=eye,
        payload_translation=np.array([0.0, 0.0, -float(model.link2_length)]),
        names=("z", "psi", "theta", "phi", "eps1", "eps2"),
    )


_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _joint_kind_axis(joint) -> tuple[int, tuple] | None:
    """(kind, axis) of a one-degree-of-freedom Pinocchio joint, None for any other."""
    name = joint.shortname()
    for prefix, kind in (("JointModelR", REVOLUTE), ("JointModelP", PRISMATIC)):
        if not name.startswith(prefix):
            continue
        rest = name[len(prefix):]
        if rest in _AXES:  # RX, RY, RZ, PX, PY, PZ
            return kind, _AXES[rest]
        if rest in ("evoluteUnaligned", "rismaticUnaligned"):
            return kind, tuple(float(v) for v in joint.extract().axis)
        if kind == REVOLUTE and rest.startswith("UB") and rest[2:] in _AXES:  # continuous (cos, sin)
            return kind, _AXES[rest[2:]]
    return None


def tables_from_pinocchio(pin_model, *, payload_joint, payload_placement=None, q_index=None) -> ModelTables:
    """Model tables of a Pinocchio model (e.g. loaded from a URDF).

    Parameters
    ----------
    pin_model : pinocchio.Model
        A tree of one-degree-of-freedom joints (revolute or prismatic, aligned or not;
        continuous joints count as revolute with the angle as coordinate), optionally
        under a floating root (free-flyer or composite joint as ``joint 1``), which is
        replaced by the held ``[z, psi, theta, phi]`` chain of the module docstring.  Lock
        rotor joints first (``pinocchio.buildReducedModel``).
    payload_joint : int or str
        Pinocchio joint (index or name) whose body carries the payload.
    payload_placement : pinocchio.SE3, optional
        The payload frame in that joint's frame (default identity); for a named frame
        ``f``, pass ``model.frames[f].placement`` (times any offset) and its ``parentJoint``.
    q_index : sequence of int, optional
        Project coordinate of each table joint.  Default: with a floating root
        ``[0, 3, 2, 1, 4, 5, ...]`` (the held root, then the other joints in Pinocchio's
        order); without one, Pinocchio's velocity order.

    Returns
    -------
    ModelTables

    Raises
    ------
    InputError
        A joint that is neither revolute nor prismatic (named), a floating joint inside the
        tree, an unknown payload joint.
    """
    import pinocchio as pin

    m = pin_model
    if isinstance(payload_joint, str):
        if not m.existJointName(payload_joint):
            raise InputError(f"payload joint {payload_joint!r} is not a joint of the model")
        payload_joint = m.getJointId(payload_joint)
    if not 0 < int(payload_joint) < m.njoints:
        raise InputError(f"payload joint {payload_joint} is not a moving joint of the model")
    placement = pin.SE3.Identity() if payload_placement is None else payload_placement
    floating = m.njoints > 1 and m.joints[1].shortname() in ("JointModelFreeFlyer", "JointModelComposite")
    rows: list[dict] = []
    table_of = {0: -1}  # pinocchio joint -> table joint of its body
    if m.inertias[0].mass != 0.0:
        raise InputError("the model's world body has mass: its root link is fixed to the world")
    for j in range(1, m.njoints):
        joint = m.joints[j]
        parent = table_of[m.parents[j]]
        R, t = m.jointPlacements[j].rotation.copy(), m.jointPlacements[j].translation.copy()
        inertia = m.inertias[j]
        body = (float(inertia.mass), inertia.lever.copy(), inertia.inertia.copy())
        if j == 1 and floating:
            for i, (kind, axis, _) in enumerate(EULER_ROOT):
                first = i == 0
                rows.append(dict(
                    parent=parent if first else len(rows) - 1, kind=kind, axis=axis,
                    R=R if first else np.eye(3), t=t if first else np.zeros(3),
                    body=body if i == 3 else (0.0, np.zeros(3), np.zeros((3, 3))), name=f"{m.names[j]}:{('z', 'psi', 'theta', 'phi')[i]}",
                ))  # fmt: skip
            table_of[j] = len(rows) - 1
            continue
        ka = _joint_kind_axis(joint)
        if ka is None:
            raise InputError(
                f"joint {m.names[j]!r} ({joint.shortname()}) is not a revolute or prismatic joint"
                + (" (a floating joint inside the tree)" if "FreeFlyer" in joint.shortname() else "")
            )
        rows.append(dict(parent=parent, kind=ka[0], axis=ka[1], R=R, t=t, body=body, name=m.names[j]))
        table_of[j] = len(rows) - 1
    n = len(rows)
    if q_index is None:
        q_index = [c for _, _, c in EULER_ROOT] + list(range(4, n)) if floating else list(range(n))
    axis = np.array([r["axis"] for r in rows], float)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return ModelTables(
        parent=np.array([r["parent"] for r in rows]),
        kind=np.array([r["kind"] for r in rows]),
        axis=axis,
        q_index=np.asarray(q_index, int),
        rotation=np.array([r["R"] for r in rows]),
        translation=np.array([r["t"] for r in rows]),
        mass=np.array([r["body"][0] for r in rows]),
        com=np.array([r["body"][1] for r in rows]),
        inertia=np.array([r["body"][2] for r in rows]),
        gravity=np.asarray(m.gravity.linear, float).copy(),
        payload_joint=table_of[int(payload_joint)],
        payload_rotation=placement.rotation.copy(),
        payload_translation=placement.translation.copy(),
        names=tuple(r["name"] for r in rows),
    )


def _c_list(values, fmt) -> str:
    return "{" + ", ".join(fmt(v) for v in values) + "}"


def render_c(tables: ModelTables, name: str = "aerogs_airframe") -> str:
    """The tables as C99 const arrays and a ``const aerogs_model name`` over them.

    The text needs ``aerogs_rbd.h`` included first; reals are written with 17 significant
    digits (exact in double, rounded once to float in a float build).

    Parameters
    ----------
    tables : ModelTables
    name : str
        A C identifier: the model's name and the prefix of its arrays.

    Returns
    -------
    str
    """
    if not name.isidentifier():
        raise InputError(f"{name!r} is not a C identifier")
    f = tables.flat()
    real = lambda v: repr(float(v)) if float(v) != 0.0 else "0.0"  # noqa: E731  (repr: shortest exact)
    lines = [f"/* model tables of a {tables.n}-joint tree (aerogs_cli/flight/model_tables.py): "
             + ", ".join(tables.names) + " */"]  # fmt: skip
    for key in ("parent", "kind", "q_index", "flags"):
        lines.append(f"static const int {name}_{key}[{tables.n}] = {_c_list(f[key], lambda v: str(int(v)))};")
    for key in ("axis", "rotation", "translation", "mass", "com", "inertia"):
        lines.append(f"static const aerogs_real {name}_{key}[{len(f[key])}] = {_c_list(f[key], real)};")
    fields = [str(tables.n)] + [f"{name}_{k}" for k in ("parent", "kind", "q_index", "axis", "rotation", "translation",
                                                         "mass", "com", "inertia", "flags")]  # fmt: skip
    fields += [_c_list(f["gravity"], real), str(int(tables.payload_joint)), _c_list(f["payload_rotation"], real),
               _c_list(f["payload_translation"], real)]  # fmt: skip
    lines.append(f"static const aerogs_model {name} = {{" + ", ".join(fields) + "};")
    return "\n".join(lines) + "\n"
