"""A URDF airframe through Pinocchio (coordinates and conventions: :mod:`.base`).

Built from the cleaned URDF (:mod:`.urdf_tree`) in two independent ways:

* **dynamics** (M, N, G of the interface): Pinocchio's free-flyer root, rotor and
  unlisted joints locked (``buildReducedModel``); the project's coordinates are mapped
  with the exact velocity map of :mod:`.freeflyer`, ``v = S(q) qd``:

      M = S^T M_p S,   N = S^T rnea(q_p, S qd, S_dot qd),   G = S^T rnea(q_p, 0, 0),

  ``rnea(q, v, a) = M_p a + h_p(q, v)``; x and y are held (their columns of S dropped).
* **plant** (simulation): the same tree under a composite root ``[PZ, RZ, RY, RX]``
  whose coordinates are the project's (in the order ``[z, psi, theta, phi]``), so the
  articulated-body algorithm gives the held-horizontal accelerations directly.

The payload, a solid cuboid ``[m_p, a, b, c]``, is added to the inertia of the grasp
frame's joint at the frame's placement composed with ``grasp_offset`` (edges along the
grasp frame's axes).  An airframe pickles as its configuration (workers rebuild it).
"""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin

from ..core.config import AirframeConfig, config_to_json
from ..core.errors import InputError
from .base import Airframe, batch, payload_batch, rk4
from .freeflyer import batch_maps, to_pinocchio
from .rotors import RotorTable
from .urdf_tree import UrdfTree, check_arm_inertia, read_urdf

__all__ = ["UrdfAirframe", "UrdfPlant", "cuboid_inertia"]

_ROTOR_NAME = re.compile(r"rotor|prop", re.IGNORECASE)


def cuboid_inertia(payload) -> pin.Inertia:
    """Inertia of a solid cuboid ``[m, a, b, c]`` about its centre, edges along x, y, z."""
    m, a, b, c = (float(x) for x in payload)
    I = (m / 12.0) * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    return pin.Inertia(m, np.zeros(3), I)


def _fail(tree: UrdfTree, msg: str) -> InputError:
    return InputError(f"airframe {tree.path}: {msg}")


class _Built:
    """One Pinocchio model of the airframe with its payload joint and buffers."""

    def __init__(self, model: pin.Model, grasp: str, offset: np.ndarray):
        self.model = model
        self.data = model.createData()
        fid = model.getFrameId(grasp)
        frame = model.frames[fid]
        self.joint = int(frame.parentJoint)
        self.place = frame.placement * pin.SE3(np.eye(3), offset)
        self._R, self._c = self.place.rotation.copy(), self.place.translation.copy()
        self.inertia0 = model.inertias[self.joint].copy()
        self.payload = None
        self.set_payload(np.zeros(4))

    def set_payload(self, p) -> None:
        key = tuple(float(x) for x in p)
        if key == self.payload:
            return
        m, a, b, c = key
        # place.act(cuboid_inertia(key)) written out: centre at the placement, R diag(I) R^T
        Ib = (m / 12.0) * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
        R = self._R
        self.model.inertias[self.joint] = self.inertia0 + pin.Inertia(m, self._c, (R * Ib) @ R.T)
        self.payload = key


def _project(S: np.ndarray, Mp: np.ndarray) -> np.ndarray:
    """``S^T M_p S`` per row: (k, nv, n), (k, nv, nv) -> (k, n, n); M_p from its upper triangle."""
    Mp = np.triu(Mp) + np.swapaxes(np.triu(Mp, 1), 1, 2)
    return np.swapaxes(S, 1, 2) @ Mp @ S


class UrdfAirframe(Airframe):
    """A vehicle from a URDF file (module docstring).

    Parameters
    ----------
    cfg : AirframeConfig
        ``kind = "urdf"``, with the path already resolved (``load_config`` does it).
    g : float
        Gravity, m/s^2.

    Raises
    ------
    InputError
        One line for every bad airframe: see :mod:`.urdf_tree` and, here, a base link
        that is not the root, an unknown joint or frame, a joint that looks like a
        rotor's left as an arm joint, a rotor frame that moves, a tilted or rank-deficient rotor layout, a
        joint without a torque limit, or rotors that cannot hover the empty vehicle.
    """

    kind = "urdf"

    def __init__(self, cfg: AirframeConfig, g: float = 9.81):
        if not isinstance(cfg, AirframeConfig) or cfg.kind != "urdf":
            raise InputError("UrdfAirframe needs an [airframe] section with kind = \"urdf\"")
        self.config = cfg
        self.g = float(g)
        self._setup()

    # pickling: the configuration only (Pinocchio objects are rebuilt)
    def __getstate__(self):
        return {"config": self.config, "g": self.g}

    def __setstate__(self, state):
        self.config, self.g = state["config"], state["g"]
        self._setup()

    def __eq__(self, other) -> bool:
        return isinstance(other, UrdfAirframe) and (other.config, other.g) == (self.config, self.g)

    def __hash__(self) -> int:
        return hash(("urdf", config_to_json(self.config), self.g))

    # -- construction --------------------------------------------------------------------
    def _setup(self) -> None:
        cfg = self.config
        tree = read_urdf(cfg.urdf)
        self.tree = tree
        if cfg.base_link is not None and cfg.base_link != tree.root:
            raise _fail(tree, f"base_link {cfg.base_link!r} is not the URDF's root link {tree.root!r}")
        for name in list(cfg.locked) + list(cfg.joints or ()) + list(cfg.joint_limits):
            if name not in tree.joints:
                raise _fail(tree, f"no joint named {name!r} (joints: {', '.join(tree.joints)})")
        for r in cfg.rotors:  # before the rotor-joint trap below, which a misnamed frame would trip
            if r.frame is not None and r.frame not in tree.masses and r.frame not in tree.joints:
                raise _fail(tree, f"rotor {r.name!r}: frame {r.frame!r} does not exist "
                                  "(not a link or joint of the URDF)")
        rotor_links = {r.frame for r in cfg.rotors if r.frame is not None}
        rotor_joints = {j for j, (_, _, c) in tree.joints.items() if c in rotor_links and tree.joints[j][0] != "fixed"}
        locked = set(cfg.locked) | rotor_joints
        if cfg.joints is not None:
            bad = [j for j in cfg.joints if j in locked or tree.joints[j][0] == "fixed"]
            if bad:
                raise _fail(tree, f"joint {bad[0]!r} cannot be an arm joint (fixed, locked or a rotor's)")
            arm = [j for j in tree.movable() if j in cfg.joints]
        else:
            arm = [j for j in tree.movable() if j not in locked]
            trap = [j for j in arm if tree.joints[j][0] == "continuous" or _ROTOR_NAME.search(tree.child_of(j))]
            if trap:
                j = trap[0]
                raise _fail(tree, f"joint {j!r} ({tree.joints[j][0]}, link {tree.child_of(j)!r}) looks like a rotor and would "
                                  "become an arm joint: name its link as a rotor frame or list it in airframe.locked; "
                                  "to control it, list it in airframe.joints")  # fmt: skip
        locked |= {j for j in tree.movable() if j not in arm}
        check_arm_inertia(tree, arm)
        self.arm_joints = tuple(arm)
        self.locked_joints = tuple(j for j in tree.movable() if j in locked)

        self._ff = self._build(pin.JointModelFreeFlyer())
        root = pin.JointModelComposite()
        for j in (pin.JointModelPZ(), pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()):
            root.addJoint(j)
        self._composite_root = root
        m = self._ff.model
        ids = [m.getJointId(j) for j in arm]
        self._joint_nq = tuple(int(m.nqs[i]) for i in ids)
        self.n = 4 + len(arm)
        self.names = ("z", "phi", "theta", "psi") + self.arm_joints
        self.units = ("m", "rad", "rad", "rad") + tuple(
            "m" if tree.joints[j][0] == "prismatic" else "rad" for j in arm
        )
        lo, hi, eff = [], [], []
        for j, i in zip(arm, ids):
            qi = m.idx_qs[i]
            if tree.joints[j][0] == "continuous":
                l, h = -np.inf, np.inf
            else:
                l, h = float(m.lowerPositionLimit[qi]), float(m.upperPositionLimit[qi])
            l, h = cfg.joint_limits.get(j, (l, h))
            lo.append(l)
            hi.append(h)
            e = float(m.effortLimit[m.idx_vs[i]]) if cfg.joint_torque_max is None else float(cfg.joint_torque_max)
            if not (np.isfinite(e) and e > 0):
                raise _fail(tree, f"joint {j!r} has no effort limit: set airframe.joint_torque_max")
            eff.append(e)
        self.joint_low, self.joint_high = np.array(lo), np.array(hi)
        self.joint_torque_max = np.array(eff)
        self.rotors = self._rotors()
        M = self.mass_matrix(np.zeros(self.n), np.zeros(4))[0]
        if not np.all(np.isfinite(M)) or np.linalg.eigvalsh(M)[0] <= 0:
            raise _fail(tree, "the mass matrix at q = 0 is not positive definite (a massless or inertia-free link?)")
        hover = self.hover()
        if not hover.feasible:
            i = int(np.argmax(hover.thrusts - self.rotors.thrust_max))
            i = i if hover.thrusts[i] > self.rotors.thrust_max[i] else int(np.argmin(hover.thrusts - self.rotors.thrust_min))
            raise _fail(tree, f"the rotors cannot hover the vehicle ({self.total_mass():.4g} kg): rotor {self.rotors.names[i]!r} "
                              f"needs {hover.thrusts[i]:.4g} N, limits [{self.rotors.thrust_min[i]:g}, {self.rotors.thrust_max[i]:g}] N")  # fmt: skip

    def _build(self, root_joint) -> _Built:
        tree, cfg = self.tree, self.config
        try:
            full = pin.buildModelFromXML(tree.xml, root_joint)
        except (RuntimeError, ValueError) as exc:
            raise _fail(tree, f"Pinocchio cannot read it ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
        full.gravity = pin.Motion(np.array([0.0, 0.0, -self.g]), np.zeros(3))
        lock = [full.getJointId(j) for j in self.locked_joints]
        model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
        model.gravity = full.gravity
        if not model.existFrame(cfg.grasp_frame):
            names = [f.name for f in model.frames if f.name not in ("universe", "root_joint")]
            raise _fail(tree, f"grasp frame {cfg.grasp_frame!r} does not exist (frames: {', '.join(names[:12])}"
                              f"{', ...' if len(names) > 12 else ''})")  # fmt: skip
        return _Built(model, cfg.grasp_frame, np.asarray(cfg.grasp_offset, float))

    def _rotors(self) -> RotorTable:
        m, d = self._ff.model, self._ff.data
        q0 = pin.neutral(m)
        pin.framesForwardKinematics(m, d, q0)
        base = d.oMi[1]
        pos, axes = [], []
        for r in self.config.rotors:
            if r.frame is not None:
                if not m.existFrame(r.frame):
                    raise _fail(self.tree, f"rotor {r.name!r}: frame {r.frame!r} does not exist")
                fid = m.getFrameId(r.frame)
                if int(m.frames[fid].parentJoint) != 1:
                    raise _fail(self.tree, f"rotor {r.name!r}: frame {r.frame!r} moves with arm joint "
                                           f"{m.names[int(m.frames[fid].parentJoint)]!r}")  # fmt: skip
                X = base.actInv(d.oMf[fid])
                pos.append(X.translation.copy())
                axes.append(np.asarray(r.axis, float) if r.axis is not None else X.rotation[:, 2].copy())
            else:
                pos.append(np.asarray(r.position, float))
                axes.append(np.asarray(r.axis if r.axis is not None else (0.0, 0.0, 1.0), float))
        return RotorTable(
            names=tuple(r.name for r in self.config.rotors), position=np.array(pos), axis=np.array(axes),
            spin=np.array([1.0 if r.spin == "ccw" else -1.0 for r in self.config.rotors]),
            k=np.array([r.k for r in self.config.rotors]),
            thrust_min=np.array([r.thrust_min for r in self.config.rotors]),
            thrust_max=np.array([r.thrust_max for r in self.config.rotors]),
        )  # fmt: skip

    # -- dynamics ------------------------------------------------------------------------
    def _states(self, q, qd, payload):
        q = batch(q, self.n, "q")
        p = payload_batch(payload)
        arrays = [q, p] if qd is None else [q, batch(qd, self.n, "qd"), p]
        k = max(a.shape[0] for a in arrays)
        if any(a.shape[0] not in (1, k) for a in arrays):
            raise InputError(f"batch sizes do not broadcast: {[a.shape[0] for a in arrays]}")
        return [np.broadcast_to(a, (k, a.shape[1])) for a in arrays]

    @staticmethod
    def _groups(p: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """``(payload, row indices)`` per distinct payload: the model's inertia is set once per group."""
        if len(p) == 1 or np.all(p == p[0]):
            return [(p[0], np.arange(len(p)))]
        uniq, inv = np.unique(p, axis=0, return_inverse=True)
        order = np.argsort(inv.ravel(), kind="stable")
        cuts = np.flatnonzero(np.diff(inv.ravel()[order])) + 1
        return [(uniq[g], rows) for g, rows in enumerate(np.split(order, cuts))]

    def mass_matrix(self, q, payload) -> np.ndarray:
        q, p = self._states(q, None, payload)
        b = self._ff
        qp, _, S, _ = batch_maps(q, np.zeros_like(q), self._joint_nq)
        Mp = np.empty((len(q), S.shape[1], S.shape[1]))
        crba, model, data = pin.crba, b.model, b.data
        for pay, rows in self._groups(p):
            b.set_payload(pay)
            for i in rows:
                Mp[i] = crba(model, data, qp[i])
        return _project(S, Mp)

    def bias_forces(self, q, qd, payload) -> np.ndarray:
        q, qd, p = self._states(q, qd, payload)
        b = self._ff
        qp, vp, S, Sd = batch_maps(q, qd, self._joint_nq)
        tau = np.empty(vp.shape)
        rnea, model, data = pin.rnea, b.model, b.data
        for pay, rows in self._groups(p):
            b.set_payload(pay)
            for i in rows:
                tau[i] = rnea(model, data, qp[i], vp[i], Sd[i])
        return (np.swapaxes(S, 1, 2) @ tau[..., None])[..., 0]

    def gravity(self, q, payload) -> np.ndarray:
        q, p = self._states(q, None, payload)
        b = self._ff
        qp, _, S, _ = batch_maps(q, np.zeros_like(q), self._joint_nq)
        tau = np.empty((len(q), S.shape[1]))
        grav, model, data = pin.computeGeneralizedGravity, b.model, b.data
        for pay, rows in self._groups(p):
            b.set_payload(pay)
            for i in rows:
                tau[i] = grav(model, data, qp[i])
        return (np.swapaxes(S, 1, 2) @ tau[..., None])[..., 0]

    def dynamics(self, q, qd, payload) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M, N and G in one pass over the states (one payload setting per state)."""
        q, qd, p = self._states(q, qd, payload)
        b = self._ff
        qp, vp, S, Sd = batch_maps(q, qd, self._joint_nq)
        k, nv = vp.shape
        Mp, tn, tg = np.empty((k, nv, nv)), np.empty((k, nv)), np.empty((k, nv))
        model, data = b.model, b.data
        crba, rnea, grav = pin.crba, pin.rnea, pin.computeGeneralizedGravity
        for pay, rows in self._groups(p):
            b.set_payload(pay)
            for i in rows:
                Mp[i] = crba(model, data, qp[i])
                tn[i] = rnea(model, data, qp[i], vp[i], Sd[i])
                tg[i] = grav(model, data, qp[i])
        St = np.swapaxes(S, 1, 2)
        return _project(S, Mp), (St @ tn[..., None])[..., 0], (St @ tg[..., None])[..., 0]

    def free_flyer(self) -> tuple[pin.Model, pin.Data]:
        """The free-flyer Pinocchio model (payload as last set) and its data, for tests."""
        return self._ff.model, self._ff.data

    def set_payload(self, payload) -> None:
        """Set the free-flyer model's payload (for tests reading :meth:`free_flyer`)."""
        self._ff.set_payload(payload_batch(payload)[0])

    @property
    def joint_nq(self) -> tuple:
        return self._joint_nq

    def total_mass(self) -> float:
        self._ff.set_payload(np.zeros(4))
        return float(sum(I.mass for I in self._ff.model.inertias))

    def centre_of_mass(self, q, payload=None) -> np.ndarray:
        b = self._ff
        b.set_payload(np.zeros(4) if payload is None else payload)
        x = np.asarray(q, float).copy()
        x[:4] = 0.0
        qp, _ = to_pinocchio(x, np.zeros(self.n), self._joint_nq)
        return np.asarray(pin.centerOfMass(b.model, b.data, qp)).copy()

    def plant(self) -> "UrdfPlant":
        return UrdfPlant(self)


class UrdfPlant:
    """Single-state plant of a URDF airframe: composite root, articulated-body algorithm.

    Coordinates in and out are the project's ``[z, phi, theta, psi, joints]``.
    """

    def __init__(self, airframe: UrdfAirframe):
        self.airframe = airframe
        self._b = airframe._build(airframe._composite_root)
        self.pin_model, self.pin_data = self._b.model, self._b.data
        self._perm = np.r_[0, 3, 2, 1, np.arange(4, airframe.n)]  # an involution
        self._nq = airframe.joint_nq
        self.payload = np.zeros(4)

    def set_payload(self, payload) -> None:
        p = payload_batch(payload)[0]
        self._b.set_payload(p)
        self.payload = p.copy()

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, float)
        head = q[[0, 3, 2, 1]]
        if all(k == 1 for k in self._nq):
            return np.concatenate([head, q[4:]])
        j = []
        for a, k in zip(q[4:], self._nq):
            j.extend([np.cos(a), np.sin(a)] if k == 2 else [a])
        return np.concatenate([head, j])

    def mass_matrix(self, q) -> np.ndarray:
        Mu = pin.crba(self.pin_model, self.pin_data, self._q(q))
        Mp = np.triu(Mu) + np.triu(Mu, 1).T
        return Mp[np.ix_(self._perm, self._perm)]

    def bias_forces(self, q, qd) -> np.ndarray:
        v = np.asarray(qd, float)[self._perm]
        return pin.nonLinearEffects(self.pin_model, self.pin_data, self._q(q), v)[self._perm].copy()

    def gravity(self, q) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.pin_model, self.pin_data, self._q(q))[self._perm].copy()

    def potential_energy(self, q) -> float:
        return float(pin.computePotentialEnergy(self.pin_model, self.pin_data, self._q(q)))

    def forward_dynamics(self, q, qd, Q) -> np.ndarray:
        v = np.asarray(qd, float)[self._perm]
        tau = np.asarray(Q, float)[self._perm]
        return pin.aba(self.pin_model, self.pin_data, self._q(q), v, tau)[self._perm].copy()

    def integrate(self, q, qd, u, disturbance, h: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Fixed-step RK4 over ``steps`` steps of ``h`` s, ``Q(t) = B(q(t)) u + disturbance``."""
        af = self.airframe
        u = np.asarray(u, float)
        dist = np.asarray(disturbance, float)
        x, v = np.asarray(q, float).copy(), np.asarray(qd, float).copy()

        def acc(xq, vq):
            return self.forward_dynamics(xq, vq, af.generalized_force(xq, u) + dist)

        x, v = rk4(acc, x, v, h, steps)
        return x, v
