"""The C law from Python: a design struct over numpy tables, stepped through cffi.

:class:`CDesign` fills the C ``aerogs_design`` struct from :class:`LawTables` (keeping
the arrays alive); :class:`CompiledLaw` is a drop-in for a Python law (``batch`` ->
``Command``); :class:`CFlightController` is a drop-in for
:class:`~aerogs_cli.design.online.FlightController` that runs the whole exported step (filter,
law, B^-1, allocation, saturation) in C.
"""

from __future__ import annotations

import numpy as np

from ..design.online import Command, Step
from .build import Runtime, load_runtime
from .tables import LawTables

__all__ = ["CDesign", "CompiledLaw", "CFlightController"]

_LOOKUP_CODE = {"centroids": 0, "samples": 1}  # what the C code searches (LookupTables.searches)
_BOUNDED = 2
_TREE = 3


class CDesign:
    """A C ``aerogs_design`` filled from tables, for one runtime (precision).

    Parameters
    ----------
    tables : LawTables
        A scheduled law, or computed torque (``law = AEROGS_LAW_COMPUTED_TORQUE``, its
        gains; the C step then runs it).
    runtime : Runtime, optional
        Default: the double-precision runtime of the tables' size n.
    bounded : bool
        Search the samples as the export does (:func:`~aerogs_cli.flight.export.search_tables`:
        the bounded lookup ``lookup_bounded.inc`` over a product grid, the k-d tree lookup
        ``lookup_tree.inc`` over a space-filling joint design) instead of the
        best-first one (the simulator's engine); same neighbours and distances.

    Raises
    ------
    ValueError
        ``bounded`` for a lookup the bounded search does not cover, or a runtime of
        another size than the tables'.
    InputError
        An airframe other than the paper's (n != 6) without model tables.
    """

    def __init__(self, tables: LawTables, runtime: Runtime | None = None, *, bounded: bool = False):
        from ..core.errors import InputError

        self.tables = tables
        self.runtime = runtime or load_runtime("double", n=tables.n)
        rt = self.runtime
        if rt.n != tables.n:
            raise ValueError(f"a runtime of n = {rt.n} cannot fly tables of n = {tables.n}")
        if tables.n != 6 and tables.model is None:
            raise InputError(f"n = {tables.n}: the C law needs the airframe's model tables (generated dynamics: "
                             "the paper airframe only)")  # fmt: skip
        ffi = rt.ffi
        dt = np.float64 if rt.precision == "double" else np.float32
        self.dtype = dt
        self._keep = []

        def arr(x, kind):
            a = np.ascontiguousarray(x, dtype={"real": dt, "int": np.int32, "short": np.int16, "byte": np.uint8}[kind])
            if a.size == 0:
                a = np.zeros(1, a.dtype)
            self._keep.append(a)
            ctype = {"real": rt.real, "int": "int", "short": "short", "byte": "unsigned char"}[kind]
            return ffi.cast(f"{ctype} *", ffi.from_buffer(a))

        s = ffi.new("aerogs_design *")
        t = tables
        s.n_clusters = t.n_clusters
        s.k = t.k
        s.gravity_online = int(t.gravity_online)
        s.M_hat, s.Kp, s.Kd = (arr(t.packed(x), "real") for x in ("M_hat", "Kp", "Kd"))
        s.N_hat = arr(t.N_hat, "real")
        s.packed = int(t.symmetric)
        lk = t.lookup
        if lk is not None:
            s.eps = lk.eps
            s.n_key = len(lk.key_source)
            s.key_source = arr(lk.key_source, "int")
            s.key_low, s.key_span, s.key_weight = (arr(x, "real") for x in (lk.key_low, lk.key_span, lk.key_weight))
            s.lookup = _LOOKUP_CODE[lk.searches]
            bt = None
            if bounded:
                from .export import search_tables

                bt = search_tables(lk)
                if bt is None:
                    raise ValueError(f"neither the bounded nor the tree lookup covers this {lk.mode!r} lookup")
            if bt is not None and hasattr(bt, "box"):  # a space-filling joint design: lookup_tree.inc
                lk = bt.lookup  # the joint points in leaf order
                s.lookup = _TREE
                s.n_slices, s.slice_labels = bt.n_slices, arr(bt.slice_labels, "short")
                s.n_tree_nodes, s.tree_node, s.tree_box = bt.n_nodes, arr(bt.node, "int"), arr(bt.box, "real")
                self.bounded_tables = bt
            elif bt is not None:
                s.lookup = _BOUNDED
                s.n_joint_factors = bt.n_joint_factors
                s.slice_radius2 = arr(bt.radius2, "real")
                s.n_slices = bt.n_slices
                s.slice_member_start = arr(bt.member_start, "int")
                s.slice_box = arr(bt.slice_box(lk), "real")
                s.slice_stride = arr(bt.joint_stride, "int")
                s.slice_values = arr(bt.slice_values(lk), "real")
                s.slice_labels = arr(bt.slice_labels, "short")
                self.bounded_tables = bt
            s.centroids = arr(lk.centroids, "real")
            sizes = lk.group_size
            dims = np.array([v.shape[1] for v in lk.group_values], np.int32)
            offsets = np.r_[0, np.cumsum(sizes * dims)[:-1]].astype(np.int32)
            s.n_groups = 0 if lk.over_centroids else len(sizes)
            s.group_size, s.group_dims = arr(sizes, "int"), arr(dims, "int")
            s.group_offset, s.group_stride = arr(offsets, "int"), arr(lk.group_stride, "int")
            s.key_group, s.key_column = arr(lk.key_group, "int"), arr(lk.key_column, "int")
            s.group_values = arr(np.concatenate([v.ravel() for v in lk.group_values]), "real")
            s.labels = arr(lk.packed_labels(), "byte")
            s.label_bits = lk.label_bits
        for i, v in enumerate(t.params):
            s.params[i] = float(v)
        if t.n_rotors > 8:
            raise InputError(f"the compiled law flies at most 8 rotors, this airframe has {t.n_rotors}")
        for i, (a, b) in enumerate(zip(np.ravel(t.alloc), np.ravel(t.alloc_inv))):
            s.alloc[i] = float(a)
            s.alloc_inv[i] = float(b)
        s.n_rotors = t.n_rotors
        s.blend_cap = arr(t.blend_cap, "real") if t.blend_cap is not None else ffi.NULL
        s.thrust_min, s.thrust_max, s.joint_torque_max = t.thrust_min, t.thrust_max, t.joint_torque_max
        s.saturation = int(t.saturation)
        s.alpha = t.alpha
        s.law = 1 if t.kind == "computed-torque" else 0
        s.ct_kp, s.ct_kd = t.ct_gains
        if t.joint_torque_limits is not None:
            if np.shape(t.joint_torque_limits) != (t.n - 4,):
                raise InputError(f"joint_torque_limits: one per arm joint ({t.n - 4}), got {np.shape(t.joint_torque_limits)}")
            s.joint_torque_limits = arr(t.joint_torque_limits, "real")
        self.model = None
        if t.model is not None:
            from .rbd import CModel

            self.model = CModel(t.model, runtime=rt)  # kept alive with the design
            s.model = self.model.struct
        self.struct = s

    def new_states(self, n: int):
        """``n`` zeroed ``aerogs_state`` (contiguous) as a cffi buffer."""
        return self.runtime.ffi.new("char[]", max(1, n) * self.runtime.state_size)

    def ptr(self, a: np.ndarray, ctype: str | None = None):
        return self.runtime.ffi.cast(f"{ctype or self.runtime.real} *", self.runtime.ffi.from_buffer(a))


def _rows(dtype, *arrays):
    return [np.ascontiguousarray(np.atleast_2d(a), dtype=dtype) for a in arrays]


class _Stepper:
    def __init__(self, design: CDesign):
        self.design = design

    def _call(self, states, q, qd, q_des, qd_des, qdd_des, payload, law_only: bool):
        d = self.design
        dt = d.dtype
        q, qd, q_des, qd_des, qdd_des, payload = _rows(dt, q, qd, q_des, qd_des, qdd_des, payload)
        n, k, nq = len(q), d.tables.k, d.tables.n
        thrust, u, Q = np.zeros((n, d.tables.n_rotors), dt), np.zeros((n, nq), dt), np.zeros((n, nq), dt)
        cl, w, sat = np.zeros((n, k), np.int64), np.zeros((n, k), dt), np.zeros(n, np.uint8)
        p = d.ptr
        d.runtime.lib.ag_step_rows(d.struct, states, n, p(q), p(qd), p(q_des), p(qd_des), p(qdd_des), p(payload),
                                   int(law_only), p(thrust), p(u), p(Q), p(cl, "long long"), p(w),
                                   p(sat, "unsigned char"))  # fmt: skip
        return thrust, u, Q, cl, w, sat.astype(bool)


class CompiledLaw(_Stepper):
    """The C blended law with the Python law's interface (``batch`` -> ``Command``).

    Parameters
    ----------
    design : CDesign
    """

    def __init__(self, design: CDesign):
        super().__init__(design)
        self._work = design.new_states(1)

    @property
    def k(self) -> int:
        return self.design.tables.k

    def batch(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        """Q (B, n) for B states (arrays (B, n), payload (B, 4)), in float64."""
        _, _, Q, cl, w, _ = self._call(self._work, q, qd, q_des, qd_des, qdd_des, payload, True)
        return Command(Q=Q.astype(float), clusters=cl, weights=w.astype(float))

    def __call__(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        return self.batch(q, qd, q_des, qd_des, qdd_des, payload).row(0)


class CFlightController(_Stepper):
    """The exported C step (filter, law, actuation) with FlightController's interface.

    Parameters
    ----------
    design : CDesign
        Its tables carry the filter gain, the limits and whether to saturate.
    """

    def __init__(self, design: CDesign):
        super().__init__(design)
        self.reset()

    def reset(self) -> None:
        """Forget the filter state of every vehicle."""
        self._states = None
        self._n = 0

    def step_batch(self, q, qd, q_des, qd_des, qdd_des, payload, rows=None) -> Step:
        """One step for B vehicles (arrays (B, n), payload (B, 4)); ``rows`` as FlightController."""
        q = np.atleast_2d(q)
        if self._states is None:
            self._n = len(q)
            self._states = self.design.new_states(self._n)
        sel = np.arange(self._n) if rows is None else np.asarray(rows)
        size = self.design.runtime.state_size
        outs = []
        # one call per contiguous run of rows, each row on its own filter state
        for b in sel:
            st = self.design.runtime.ffi.cast("char *", self._states) + int(b) * size
            outs.append(self._call(st, q[b], qd[b], q_des[b], qd_des[b], qdd_des[b], payload[b], False))
        thrust, u, Q, cl, w, sat = (np.concatenate([o[i] for o in outs]) for i in range(6))
        f = float
        return Step(thrust.astype(f), u[:, 4:].astype(f), u.astype(f), Q.astype(f), cl, w.astype(f), sat)

    def step(self, q, qd, q_des, qd_des, qdd_des, payload) -> Step:
        """One step of one vehicle: arrays (n,), payload (4,)."""
        s = self.step_batch(*(np.asarray(a, float)[None] for a in (q, qd, q_des, qd_des, qdd_des, payload)))
        return Step(s.rotor_thrusts[0], s.joint_torques[0], s.u[0], s.Q[0], s.clusters[0], s.weights[0],
                    bool(s.saturated[0]))  # fmt: skip

    def diagnostics(self, row: int = 0) -> dict:
        """Samples visited by the last and the largest lookup, and exhaustive scans, of one vehicle."""
        ffi = self.design.runtime.ffi
        return _diagnostics(ffi, ffi.cast("char *", self._states) + row * self.design.runtime.state_size, self.design)


def _diagnostics(ffi, state_ptr, design: CDesign) -> dict:
    out = ffi.new("long[3]")
    design.runtime.lib.ag_state_diagnostics(state_ptr, out)
    return {"visited": int(out[0]), "visited_max": int(out[1]), "exhaustive": int(out[2])}
