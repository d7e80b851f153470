"""``aerogs export``: a finished design as flight code (C99) and as JSON tables.

The folder holds

``aerogs.h``
    the API (types, one call per control step ``aerogs_step``) with the size
    (``AEROGS_N`` degrees of freedom) and capacities of this design;
``aerogs.c``
    the law (the same source the simulator's C engine runs: the scheduled blend, or
    exact computed torque), the model terms it needs online (the paper airframe's
    generated expressions, or the rigid-body algorithms over the airframe's model
    tables), and every table as ``const`` data with the design instance
    ``aerogs_default_design``;
``example.c``
    a hover step, printing the rotor thrusts and joint torques;
``aerogs_tables.json``
    the same tables and constants, with the schema version, for other targets.

Build: ``cc -std=c99 -O2 example.c aerogs.c -lm`` (add ``-DAEROGS_FLOAT`` for float).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._version import __version__
from .tree import TreeTables, tree_supported, tree_tables
from .build import C_DIR
from .destination import check_export_destination
from .example import example_source
from .export_json import law_json
from .model_tables import render_c
from .tables import LawTables

__all__ = ["EXPORT_SCHEMA", "ACK_MACRO", "TableSize", "ExportResult", "export_tables", "export_design", "table_sizes",
           "DEFAULT_HEAP", "search_tables"]

#: Version of the exported interface and JSON layout.
EXPORT_SCHEMA = 1
#: Frontier capacity of an exported samples lookup (a larger search scans every sample).
DEFAULT_HEAP = 512


@dataclass(frozen=True)
class TableSize:
    """One exported table: name, shape, C type, bytes in the double and float builds."""

    name: str
    shape: tuple
    ctype: str
    bytes_double: int
    bytes_float: int


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_tables` wrote.

    Attributes
    ----------
    folder : Path
    files : list of Path
    tables : list of TableSize
    state_bytes : dict
        ``sizeof(aerogs_state)`` on this host for ``double`` and ``float``.
    capacities : dict
        The ``AEROGS_*_MAX`` values of the header.
    """

    folder: Path
    files: list
    tables: list
    state_bytes: dict
    capacities: dict

    @property
    def total_double(self) -> int:
        return sum(t.bytes_double for t in self.tables)

    @property
    def total_float(self) -> int:
        return sum(t.bytes_float for t in self.tables)


def _named_tables(t: LawTables, bt=None) -> list[tuple[str, np.ndarray, str]]:
    """(C name, array, kind) of every table; kind is real, int or byte (computed torque
    has none: its model is the airframe's tables or the generated expressions)."""
    lk = t.lookup
    lim = [] if t.joint_torque_limits is None else [("joint_torque_limits", np.asarray(t.joint_torque_limits), "real")]
    if lk is None:
        return lim
    sizes = lk.group_size
    dims = np.array([v.shape[1] for v in lk.group_values], np.int32)
    offsets = np.r_[0, np.cumsum(sizes * dims)[:-1]].astype(np.int32)
    out = [
        ("M_hat", t.packed("M_hat"), "real"), ("N_hat", t.N_hat, "real"), ("Kp", t.packed("Kp"), "real"),
        ("Kd", t.packed("Kd"), "real"),
        ("key_source", lk.key_source, "int"), ("key_low", lk.key_low, "real"), ("key_span", lk.key_span, "real"),
        ("key_weight", lk.key_weight, "real"),
    ]  # fmt: skip
    out += lim
    if t.blend_cap is not None:
        out.append(("blend_cap", t.blend_cap, "real"))
    if isinstance(bt, TreeTables):  # the tree lookup reads point-major labels, not the grid's
        out += [("tree_node", bt.node, "int"), ("tree_box", bt.box, "real"), ("slice_labels", bt.slice_labels, "short")]
    elif bt is not None:  # the bounded lookup reads the slice groups' labels, not the grid's
        out += [("slice_radius2", bt.radius2, "real"),
                ("slice_member_start", bt.member_start, "int"), ("slice_values", bt.slice_values(lk), "real"),
                ("slice_box", bt.slice_box(lk), "real"),
                ("slice_stride", bt.joint_stride, "int"), ("slice_labels", bt.slice_labels, "short")]  # fmt: skip
    if lk.over_centroids:
        out.append(("centroids", lk.centroids, "real"))
    else:
        out += [
            ("group_size", sizes, "int"), ("group_dims", dims, "int"), ("group_offset", offsets, "int"),
            ("group_stride", lk.group_stride, "int"), ("key_group", lk.key_group, "int"),
            ("key_column", lk.key_column, "int"),
            ("group_values", np.concatenate([v.ravel() for v in lk.group_values]), "real"),
        ]  # fmt: skip
        if bt is None:
            out.append(("labels", lk.packed_labels(), "byte"))
    return out


#: The C lookup of each search's tables (None: the best-first enumeration).
_LOOKUP_MACRO = {"BoundedTables": "AEROGS_LOOKUP_BOUNDED", "TreeTables": "AEROGS_LOOKUP_TREE",
                 "NoneType": "AEROGS_LOOKUP_SAMPLES"}


def search_tables(lk):
    """The one place that decides how flight code searches a samples lookup: the bounded
    scan of a product grid (:mod:`.bounded`), the k-d tree scan of a space-filling
    joint design (:mod:`.tree`), or None (the best-first enumeration; a centroids lookup)."""
    if lk is None or lk.over_centroids:
        return None
    if lk.bounded_supported:
        from .bounded import bounded_tables

        return bounded_tables(lk)
    if tree_supported(lk):
        return tree_tables(lk)
    return None


_BYTES = {"real": (8, 4), "int": (4, 4), "short": (2, 2), "byte": (1, 1)}
_CTYPE = {"real": "aerogs_real", "int": "int", "short": "short", "byte": "unsigned char"}


def table_sizes(t: LawTables, bt=None) -> list[TableSize]:
    """Size of every table of the exported design, in both builds (``bt``: the bounded
    lookup's tables, if exported)."""
    out = []
    for name, a, kind in _named_tables(t, bt):
        bd, bf = _BYTES[kind]
        out.append(TableSize(name, tuple(np.shape(a)), _CTYPE[kind], int(np.size(a)) * bd, int(np.size(a)) * bf))
    return out


def _capacities(t: LawTables, heap: int, bt=None) -> dict:
    lk = t.lookup
    samples = lk is not None and not lk.over_centroids
    values = (int(lk.group_size.sum()) + (bt.n_slices if bt is not None else 0)) if samples else 1  # the groups' terms after the values
    caps = {
        "AEROGS_N": t.n,
        "AEROGS_K_MAX": max(1, t.k),
        "AEROGS_CLUSTERS_MAX": max(1, t.n_clusters),
        # (2 without samples: at 1, gcc -O2 -Wmaybe-uninitialized flags the bounded search's
        # per-factor arrays, code a centroids design never runs; -Werror builds then fail)
        "AEROGS_GROUPS_MAX": max(1, len(lk.group_values)) if samples else 2,
        "AEROGS_VALUES_MAX": max(1, values) if samples else 1,
        "AEROGS_HEAP_MAX": heap if samples and not isinstance(bt, TreeTables) else 1,  # (the frontier: best-first)
    }
    if t.n_rotors != 4:
        caps["AEROGS_ROTORS_MAX"] = t.n_rotors
    if t.model is not None:  # gravity (and computed torque's M, N) over the airframe's model tables
        caps["AEROGS_WITH_RBD"] = 1
        caps["AEROGS_NV_MAX"] = t.model.n
    if t.kind == "computed-torque":
        caps["AEROGS_WITH_COMPUTED_TORQUE"] = 1
        if t.model is None:  # the paper airframe's generated M and N
            caps["AEROGS_WITH_MASS_BIAS"] = 1
    return caps


def _state_bytes(caps: dict) -> dict:
    """sizeof(aerogs_state) for both precisions on this host (cffi computes the layout)."""
    import cffi

    out = {}
    for real in ("double", "float"):
        ffi = cffi.FFI()
        ffi.cdef(f"""
        typedef struct {{ {real} key; unsigned short rank[{caps['AEROGS_GROUPS_MAX']}]; }} node;
        typedef struct {{
            {real} qd_filtered[{caps['AEROGS_N']}]; int started;
            {real} value_dist[{caps['AEROGS_VALUES_MAX']}];
            unsigned short value_heap[{caps['AEROGS_VALUES_MAX']}];
            unsigned short value_order[{caps['AEROGS_VALUES_MAX']}];
            int heap_n[{caps['AEROGS_GROUPS_MAX']}]; int order_n[{caps['AEROGS_GROUPS_MAX']}];
            int merge_key[{caps['AEROGS_GROUPS_MAX']}];
            int merge_lo[{caps['AEROGS_GROUPS_MAX']}]; int merge_hi[{caps['AEROGS_GROUPS_MAX']}];
            int group_cached[{caps['AEROGS_GROUPS_MAX']}]; {real} group_key[{2 * caps['AEROGS_N'] + 4}];
            node frontier[{caps['AEROGS_HEAP_MAX']}];
            {real} cluster_dist[{caps['AEROGS_CLUSTERS_MAX']}];
            long visited; long visited_max; long exhaustive;
        }} state;""")
        out[real] = int(ffi.sizeof("state"))
    return out


def _c_array(name: str, a: np.ndarray, kind: str) -> str:
    flat = np.asarray(a).ravel()
    if flat.size == 0:
        flat = np.zeros(1, flat.dtype)
    if kind == "real":
        items = [repr(float(x)) for x in flat]
    else:
        items = [str(int(x)) for x in flat]
    lines = [", ".join(items[i : i + 6]) for i in range(0, len(items), 6)]
    shape = "x".join(map(str, np.shape(a))) or "1"
    body = ",\n    ".join(lines)
    return f"/* {name}: {shape} */\nstatic const {_CTYPE[kind]} ag_{name}[{flat.size}] = {{\n    {body}\n}};\n"


def _header(t: LawTables, caps: dict, meta: dict) -> str:
    base = (C_DIR / "aerogs.h").read_text()
    note = str(meta.get("note", "")).replace("*/", "* /")
    lines = [f"/* generated by aerogs {__version__} export (schema {EXPORT_SCHEMA}): {note} */"]
    if meta.get("certified") is False:
        lines += [_uncertified_guard(str(meta.get("uncertified_reason", "")))]
    lines += [f"#ifndef {k}\n#define {k} {v}\n#endif" for k, v in caps.items()]
    api = """
/* The exported design, and one control step with it. */
extern const aerogs_design aerogs_default_design;
void aerogs_step(aerogs_state *state, const aerogs_real q[AEROGS_N], const aerogs_real qd_measured[AEROGS_N],
                 const aerogs_real q_des[AEROGS_N], const aerogs_real qd_des[AEROGS_N],
                 const aerogs_real qdd_des[AEROGS_N], const aerogs_real payload[4], aerogs_output *out);

#endif /* AEROGS_H */
"""
    body = base.rsplit("#endif /* AEROGS_H */", 1)[0]
    return "\n".join(lines) + "\n" + body + api.lstrip("\n")


#: The macro a user defines to build flight code of a design that is not certified.
ACK_MACRO = "AEROGS_ACK_UNCERTIFIED"


def _uncertified_guard(reason: str) -> str:
    """Preprocessor lines that stop the build unless :data:`ACK_MACRO` is defined."""
    text = " ".join(reason.split()).replace("\\", "/").replace('"', "'")
    return (f"/* This design is NOT certified: {text.replace('*/', '* /')} */\n"
            f"#ifndef {ACK_MACRO}\n"
            f'#error "aerogs: this design is not certified; define {ACK_MACRO} to build it anyway (see aerogs_tables.json meta)"\n'
            f"#endif")  # fmt: skip


_MATH_INCLUDE = '#include "aerogs_math.h"\n'


def _source(t: LawTables, bt=None) -> str:
    law = (C_DIR / "aerogs_law.c").read_text()
    dyn = (C_DIR / "dynamics.inc").read_text() if t.n == 6 else ""  # the paper airframe's expressions
    if t.kind != "computed-torque":
        # the blended law needs the gravity term only (M and N are behind AEROGS_WITH_MASS_BIAS)
        dyn = re.sub(r"#ifdef AEROGS_WITH_MASS_BIAS.*?#endif /\* AEROGS_WITH_MASS_BIAS \*/\n", "", dyn, flags=re.S)
    law = law.replace('#include "dynamics.inc"\n', dyn)
    law = law.replace('#include "lookup_bounded.inc"\n', (C_DIR / "lookup_bounded.inc").read_text())
    law = law.replace('#include "lookup_tree.inc"\n', (C_DIR / "lookup_tree.inc").read_text())
    if t.model is not None:  # the rigid-body algorithms, inlined where the law includes them
        rbd_h = (C_DIR / "aerogs_rbd.h").read_text().replace('#include "aerogs.h"\n', "")
        rbd_c = (C_DIR / "aerogs_rbd.c").read_text().replace('#include "aerogs_rbd.h"\n', rbd_h)
        law = law.replace('#include "aerogs_rbd.c"\n', rbd_c.replace(_MATH_INCLUDE, ""))
    law = law.replace(_MATH_INCLUDE, (C_DIR / "aerogs_math.h").read_text())  # the precision macros, once
    lk = t.lookup
    parts = [law, "\n/* ---- the design's tables ---- */\n"]
    for name, a, kind in _named_tables(t, bt):
        parts.append(_c_array(name, a, kind))
    if t.model is not None:
        parts.append(render_c(t.model, "ag_airframe"))

    def reals(x):
        return "{" + ", ".join(repr(float(v)) for v in np.ravel(x)) + "}"

    fields = {"n_clusters": t.n_clusters, "k": t.k, "gravity_online": int(t.gravity_online)}
    if lk is not None:
        samples = not lk.over_centroids
        fields.update({
            "M_hat": "ag_M_hat", "N_hat": "ag_N_hat", "Kp": "ag_Kp", "Kd": "ag_Kd", "packed": int(t.symmetric),
            "eps": repr(lk.eps),
            "n_key": len(lk.key_source), "key_source": "ag_key_source", "key_low": "ag_key_low",
            "key_span": "ag_key_span", "key_weight": "ag_key_weight",
            "lookup": _LOOKUP_MACRO[type(bt).__name__] if samples else "AEROGS_LOOKUP_CENTROIDS",
            "centroids": "0" if samples else "ag_centroids",
            "n_groups": len(lk.group_values) if samples else 0,
        })  # fmt: skip
        for name in ("group_size", "group_dims", "group_offset", "group_stride", "key_group", "key_column",
                     "group_values", "labels"):  # fmt: skip
            fields[name] = f"ag_{name}" if samples and (name != "labels" or bt is None) else "0"
        fields["label_bits"] = lk.label_bits
    fields.update({
        "params": reals(np.r_[t.params, np.zeros(4)]), "alloc": reals(t.alloc), "alloc_inv": reals(t.alloc_inv),
        "thrust_min": repr(t.thrust_min), "thrust_max": repr(t.thrust_max),
        "joint_torque_max": repr(t.joint_torque_max), "saturation": int(t.saturation), "alpha": repr(t.alpha),
    })  # fmt: skip
    bounded = bt is not None and not isinstance(bt, TreeTables)
    fields["n_joint_factors"] = bt.n_joint_factors if bounded else 0
    fields["n_slices"] = bt.n_slices if bt is not None else 0
    for name in ("slice_radius2", "slice_member_start", "slice_values", "slice_box",
                 "slice_stride", "slice_labels"):  # fmt: skip
        fields[name] = f"ag_{name}" if bounded or (bt is not None and name == "slice_labels") else "0"
    if isinstance(bt, TreeTables):
        fields.update(n_tree_nodes=bt.n_nodes, tree_node="ag_tree_node", tree_box="ag_tree_box")
    if t.n_rotors != 4:
        fields["n_rotors"] = t.n_rotors
    if t.joint_torque_limits is not None:
        fields["joint_torque_limits"] = "ag_joint_torque_limits"
    if t.blend_cap is not None:
        fields["blend_cap"] = "ag_blend_cap"
    if t.kind == "computed-torque":
        fields.update(law="AEROGS_LAW_COMPUTED_TORQUE", ct_kp=repr(t.ct_gains[0]), ct_kd=repr(t.ct_gains[1]))
    if t.model is not None:
        fields["model"] = "&ag_airframe"
    init = ",\n    ".join(f".{k} = {v}" for k, v in fields.items())
    parts.append(f"\nconst aerogs_design aerogs_default_design = {{\n    {init}\n}};\n")
    parts.append("""
void aerogs_step(aerogs_state *state, const aerogs_real q[AEROGS_N], const aerogs_real qd_measured[AEROGS_N],
                 const aerogs_real q_des[AEROGS_N], const aerogs_real qd_des[AEROGS_N],
                 const aerogs_real qdd_des[AEROGS_N], const aerogs_real payload[4], aerogs_output *out)
{
    aerogs_step_design(&aerogs_default_design, state, q, qd_measured, q_des, qd_des, qdd_des, payload, out);
}
""")
    return "".join(parts)


def export_tables(t: LawTables, folder: Path, *, meta: dict | None = None, heap: int = DEFAULT_HEAP,
                  lookup: str = "bounded") -> ExportResult:
    """Write the flight-code folder of a law, atomically.

    Parameters
    ----------
    t : LawTables
        A scheduled law, or computed torque (no tables; M and N online from the model).
    folder : Path
        Replaced as a whole (:func:`aerogs_cli.artifacts.folder.write_folder`): a failure
        leaves the previous folder as it was, never a mix of old and new files.
    meta : dict, optional
        Provenance recorded in the header comment and the JSON (e.g. config hash).
        ``certified = False`` (with ``uncertified_reason``) adds a guard to ``aerogs.h``:
        the code builds only with ``-DAEROGS_ACK_UNCERTIFIED``.
    heap : int
        Frontier capacity of a samples lookup.
    lookup : {"bounded", "best-first"}
        How the exported code searches the samples: the bounded scan
        (``lookup_bounded.inc`` over a product grid, ``lookup_tree.inc`` over a
        space-filling joint design: :func:`search_tables`) or the best-first
        enumeration; same neighbours.

    Returns
    -------
    ExportResult
    """
    from ..artifacts.folder import write_folder

    if t.kind not in ("scheduled", "computed-torque"):
        raise ValueError(f"no flight code for a {t.kind!r} law")
    if lookup not in ("bounded", "best-first"):
        raise ValueError(f"unknown export lookup {lookup!r}")
    if t.n != 6 and t.model is None:
        raise ValueError(f"n = {t.n}: the flight code needs the airframe's model tables")
    bt = search_tables(t.lookup) if lookup == "bounded" else None
    if isinstance(bt, TreeTables):  # the joint points in leaf order (the best-first lookup answers the same)
        t = dataclasses.replace(t, lookup=bt.lookup)
    meta = dict(meta or {})
    if t.lookup is not None and not t.lookup.over_centroids:
        meta["samples_search"] = {"BoundedTables": "bounded", "TreeTables": "tree"}.get(type(bt).__name__, "best-first")
    caps = _capacities(t, heap, bt)
    sizes = table_sizes(t, bt)
    files = {
        "aerogs.h": lambda: _header(t, caps, meta),
        "aerogs.c": lambda: _source(t, bt),
        "example.c": lambda: example_source(t.n_rotors, t.n),
        "aerogs_tables.json": lambda: law_json(t, caps, meta, sizes, bt, schema=EXPORT_SCHEMA),
    }
    paths = write_folder(folder, files)
    return ExportResult(Path(folder), paths, sizes, _state_bytes(caps), caps)


def export_design(design, out: Path | None = None, *, controller: str = "scheduled", heap: int = DEFAULT_HEAP,
                  lookup: str = "bounded") -> ExportResult:
    """Export a finished design (:class:`aerogs_cli.design.Design`) to the folder ``out``.

    Everything comes from the design folder: the law's constants, the model constants
    and actuator limits, the control rate and saturation (the config recorded by
    ``validate``), the filter constant (``gains.h5``) and the lookup settings.  A design
    read with ``allow_uncertified`` exports with a build guard (:data:`ACK_MACRO`) and
    the reason in the JSON.

    Parameters
    ----------
    design : Design
        From :func:`aerogs_cli.design.load_design`.
    out : Path, optional
        Default ``<design>/export``; replaced as a whole (see :func:`aerogs_cli.flight.destination.check_export_destination`).
    controller : str
        A registered controller with C tables (:func:`aerogs_cli.laws.registry.exportable`).
    heap : int
        Frontier capacity of a samples lookup.
    lookup : {"bounded", "best-first"}
        See :func:`export_tables`.

    Raises
    ------
    InputError
        An unknown controller, a lookup the C tables cannot represent, or an ``out`` that
        would overwrite the design or a folder that is not an export.
    """
    from ..core.errors import InputError
    from .tables import law_tables

    from ..laws.registry import exportable

    if controller not in exportable():
        raise InputError(f"--controller: {controller!r} cannot be exported (it has no C tables; "
                         f"one of {', '.join(exportable())})")  # fmt: skip
    out = check_export_destination(Path(out) if out is not None else design.folder / "export", design.folder)
    cfg = design.config
    bc = design.controller(controller)
    samples, clusters = design.artifacts["sample"], design.artifacts["cluster"]
    from ..airframe import airframe

    t = law_tables(bc.controller, airframe(cfg), saturation=cfg.simulate.saturation, T=bc.T,
                   dt=1.0 / cfg.simulate.control_rate, samples_schedule=np.asarray(samples["schedule"], float),
                   labels=np.asarray(clusters["labels"]))  # fmt: skip
    import hashlib

    from ..core.config import config_to_json

    reason = design.uncertified
    meta = {
        "note": f"{controller}: {bc.note}" + ("" if not reason else " (NOT CERTIFIED)"),
        "controller": controller,
        "design": str(design.folder),
        "certified": not reason,
        "config_sha256": hashlib.sha256(config_to_json(cfg).encode()).hexdigest(),
        "inputs": {k: str(a.attrs.get("content_sha256", "")) for k, a in design.artifacts.items()},
        "control_rate_hz": cfg.simulate.control_rate,
        "filter_T_s": bc.T,
    }
    if reason:
        meta["uncertified_reason"] = reason
    return export_tables(t, out, meta=meta, heap=heap, lookup=lookup)
