"""``aerogs export``: a finished design as flight code (C99) and as JSON tables.

The folder holds

``aerogs.h``
    the API (types, one call per control step ``aerogs_step``) with capacities sized
    for this design;
``aerogs.c``
    the law (the same source the simulator's C engine runs), the generated gravity
    term, and every table as ``const`` data with the design instance
    ``aerogs_default_design``;
``example.c``
    a hover step, printing the rotor thrusts and joint torques;
``aerogs_tables.json``
    the same tables and constants, with the schema version, for other targets.

Build: ``cc -std=c99 -O2 example.c aerogs.c -lm`` (add ``-DAEROGS_FLOAT`` for float).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from .build import C_DIR
from .tables import LawTables

__all__ = ["EXPORT_SCHEMA", "TableSize", "ExportResult", "export_tables", "table_sizes", "DEFAULT_HEAP"]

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


def _named_tables(t: LawTables) -> list[tuple[str, np.ndarray, str]]:
    """(C name, array, kind) of every table; kind is real, int or byte."""
    lk = t.lookup
    sizes = lk.group_size
    dims = np.array([v.shape[1] for v in lk.group_values], np.int32)
    offsets = np.r_[0, np.cumsum(sizes * dims)[:-1]].astype(np.int32)
    out = [
        ("M_hat", t.packed("M_hat"), "real"), ("N_hat", t.N_hat, "real"), ("Kp", t.packed("Kp"), "real"),
        ("Kd", t.packed("Kd"), "real"),
        ("key_source", lk.key_source, "int"), ("key_low", lk.key_low, "real"), ("key_span", lk.key_span, "real"),
        ("key_weight", lk.key_weight, "real"),
    ]  # fmt: skip
    if lk.mode == "centroids":
        out.append(("centroids", lk.centroids, "real"))
    else:
        out += [
            ("group_size", sizes, "int"), ("group_dims", dims, "int"), ("group_offset", offsets, "int"),
            ("group_stride", lk.group_stride, "int"), ("key_group", lk.key_group, "int"),
            ("key_column", lk.key_column, "int"),
            ("group_values", np.concatenate([v.ravel() for v in lk.group_values]), "real"),
            ("labels", lk.packed_labels(), "byte"),
        ]  # fmt: skip
    return out


_BYTES = {"real": (8, 4), "int": (4, 4), "byte": (1, 1)}
_CTYPE = {"real": "aerogs_real", "int": "int", "byte": "unsigned char"}


def table_sizes(t: LawTables) -> list[TableSize]:
    """Size of every table of the exported design, in both builds."""
    out = []
    for name, a, kind in _named_tables(t):
        bd, bf = _BYTES[kind]
        out.append(TableSize(name, tuple(np.shape(a)), _CTYPE[kind], int(np.size(a)) * bd, int(np.size(a)) * bf))
    return out


def _capacities(t: LawTables, heap: int) -> dict:
    lk = t.lookup
    samples = lk.mode != "centroids"
    return {
        "AEROGS_K_MAX": max(1, t.k),
        "AEROGS_CLUSTERS_MAX": max(1, t.n_clusters),
        "AEROGS_GROUPS_MAX": max(1, len(lk.group_values)) if samples else 1,
        "AEROGS_VALUES_MAX": max(1, int(lk.group_size.sum())) if samples else 1,
        "AEROGS_HEAP_MAX": heap if samples else 1,
    }


def _state_bytes(caps: dict) -> dict:
    """sizeof(aerogs_state) for both precisions on this host (cffi computes the layout)."""
    import cffi

    out = {}
    for real in ("double", "float"):
        ffi = cffi.FFI()
        ffi.cdef(f"""
        typedef struct {{ {real} key; unsigned short rank[{caps['AEROGS_GROUPS_MAX']}]; }} node;
        typedef struct {{
            {real} qd_filtered[6]; int started;
            {real} value_dist[{caps['AEROGS_VALUES_MAX']}];
            unsigned short value_heap[{caps['AEROGS_VALUES_MAX']}];
            unsigned short value_order[{caps['AEROGS_VALUES_MAX']}];
            int heap_n[{caps['AEROGS_GROUPS_MAX']}]; int order_n[{caps['AEROGS_GROUPS_MAX']}];
            int merge_key[{caps['AEROGS_GROUPS_MAX']}];
            int merge_lo[{caps['AEROGS_GROUPS_MAX']}]; int merge_hi[{caps['AEROGS_GROUPS_MAX']}];
            int group_cached[{caps['AEROGS_GROUPS_MAX']}]; {real} group_key[16];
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
    lines = [f"/* generated by aerogs {__version__} export (schema {EXPORT_SCHEMA}): {meta.get('note', '')} */"]
    lines += [f"#ifndef {k}\n#define {k} {v}\n#endif" for k, v in caps.items()]
    api = """
/* The exported design, and one control step with it. */
extern const aerogs_design aerogs_default_design;
void aerogs_step(aerogs_state *state, const aerogs_real q[6], const aerogs_real qd_measured[6],
                 const aerogs_real q_des[6], const aerogs_real qd_des[6], const aerogs_real qdd_des[6],
                 const aerogs_real payload[4], aerogs_output *out);

#endif /* AEROGS_H */
"""
    body = base.rsplit("#endif /* AEROGS_H */", 1)[0]
    return "\n".join(lines) + "\n" + body + api.lstrip("\n")


def _source(t: LawTables) -> str:
    law = (C_DIR / "aerogs_law.c").read_text()
    dyn = (C_DIR / "dynamics.inc").read_text()
    # the flight law needs the gravity term only (M and N are behind AEROGS_WITH_MASS_BIAS)
    dyn = re.sub(r"#ifdef AEROGS_WITH_MASS_BIAS.*?#endif /\* AEROGS_WITH_MASS_BIAS \*/\n", "", dyn, flags=re.S)
    law = law.replace('#include "dynamics.inc"\n', dyn)
    lk = t.lookup
    parts = [law, "\n/* ---- the design's tables ---- */\n"]
    for name, a, kind in _named_tables(t):
        parts.append(_c_array(name, a, kind))

    def reals(x):
        return "{" + ", ".join(repr(float(v)) for v in np.ravel(x)) + "}"

    samples = lk.mode != "centroids"
    fields = {
        "n_clusters": t.n_clusters, "k": t.k, "gravity_online": int(t.gravity_online),
        "M_hat": "ag_M_hat", "N_hat": "ag_N_hat", "Kp": "ag_Kp", "Kd": "ag_Kd", "packed": int(t.symmetric),
        "eps": repr(lk.eps),
        "n_key": len(lk.key_source), "key_source": "ag_key_source", "key_low": "ag_key_low",
        "key_span": "ag_key_span", "key_weight": "ag_key_weight",
        "lookup": "AEROGS_LOOKUP_SAMPLES" if samples else "AEROGS_LOOKUP_CENTROIDS",
        "centroids": "0" if samples else "ag_centroids",
        "n_groups": len(lk.group_values) if samples else 0,
    }  # fmt: skip
    for name in ("group_size", "group_dims", "group_offset", "group_stride", "key_group", "key_column",
                 "group_values", "labels"):  # fmt: skip
        fields[name] = f"ag_{name}" if samples else "0"
    fields["label_bits"] = lk.label_bits
    fields.update({
        "params": reals(np.r_[t.params, np.zeros(4)]), "alloc": reals(t.alloc), "alloc_inv": reals(t.alloc_inv),
        "thrust_min": repr(t.thrust_min), "thrust_max": repr(t.thrust_max),
        "joint_torque_max": repr(t.joint_torque_max), "saturation": int(t.saturation), "alpha": repr(t.alpha),
    })  # fmt: skip
    init = ",\n    ".join(f".{k} = {v}" for k, v in fields.items())
    parts.append(f"\nconst aerogs_design aerogs_default_design = {{\n    {init}\n}};\n")
    parts.append("""
void aerogs_step(aerogs_state *state, const aerogs_real q[6], const aerogs_real qd_measured[6],
                 const aerogs_real q_des[6], const aerogs_real qd_des[6], const aerogs_real qdd_des[6],
                 const aerogs_real payload[4], aerogs_output *out)
{
    aerogs_step_design(&aerogs_default_design, state, q, qd_measured, q_des, qd_des, qdd_des, payload, out);
}
""")
    return "".join(parts)


#: State, reference and payload the example steps with (also used by the tests).
EXAMPLE_INPUT = {
    "q": [1.0, 0.01, -0.02, 0.0, 0.3, -0.4],
    "qd": [0.0, 0.0, 0.0, 0.0, 0.5, -0.2],
    "q_des": [1.0, 0.0, 0.0, 0.0, 0.35, -0.35],
    "qd_des": [0.0, 0.0, 0.0, 0.0, 0.4, -0.3],
    "qdd_des": [0.0, 0.0, 0.0, 0.0, -0.2, 0.1],
    "payload": [0.5, 0.4, 0.05, 0.05],
}

_EXAMPLE = """/* Example: three control steps at one state; prints rotor thrusts and joint torques.
 * Build: cc -std=c99 -O2 example.c aerogs.c -lm   (add -DAEROGS_FLOAT for float) */
#include <stdio.h>

#include "aerogs.h"

static aerogs_state state; /* one per vehicle; static storage starts zeroed */

int main(void)
{
    const aerogs_real q[6] = {Q};
    const aerogs_real qd[6] = {QD};
    const aerogs_real q_des[6] = {Q_DES};
    const aerogs_real qd_des[6] = {QD_DES};
    const aerogs_real qdd_des[6] = {QDD_DES};
    const aerogs_real payload[4] = {PAYLOAD}; /* declared m_p [kg], a, b, c [m] */
    aerogs_output out;
    int step, i;
    aerogs_reset(&state);
    for (step = 0; step < 3; ++step) {
        aerogs_step(&state, q, qd, q_des, qd_des, qdd_des, payload, &out);
        printf("step %d thrust", step);
        for (i = 0; i < 4; ++i) {
            printf(" %.17g", (double)out.thrust[i]);
        }
        printf(" joint_torque %.17g %.17g clusters", (double)out.joint_torque[0], (double)out.joint_torque[1]);
        for (i = 0; i < aerogs_default_design.k; ++i) {
            printf(" %d:%.4f", out.cluster[i], (double)out.weight[i]);
        }
        printf(" saturated %d\\n", out.saturated);
    }
    return 0;
}
"""


def _example() -> str:
    text = _EXAMPLE
    for key, vals in EXAMPLE_INPUT.items():
        text = text.replace("{" + key.upper() + "}", "{" + ", ".join(repr(float(v)) for v in vals) + "}")
    return text


def _json(t: LawTables, caps: dict, meta: dict, sizes: list[TableSize]) -> str:
    lk = t.lookup

    def lst(a):
        return np.asarray(a).tolist()

    doc = {
        "schema": "aerogs-law-tables",
        "schema_version": EXPORT_SCHEMA,
        "aerogs_version": __version__,
        "meta": meta,
        "conventions": {
            "q": ["z", "phi", "theta", "psi", "eps1", "eps2"], "units": "SI (m, rad, kg, N, N m, s)",
            "schedule": ["eps1", "eps2", "z_dot", "phi_dot", "theta_dot", "psi_dot", "eps1_dot", "eps2_dot",
                         "m_p", "a", "b", "c"],
            "key_sources": "0-11 schedule, 12-14 payload central inertia m(b^2+c^2)/12, m(a^2+c^2)/12, m(a^2+b^2)/12, "
                           "15-18 sqrt of m_p and of those inertias",
            "packed": "M_hat, Kp, Kd: if packed, each row holds the 21 upper-triangle entries (i <= j, row by row)",
            "law": "Q = sum_i w_i [M_hat_i qdd_des + Kd_i (qd_des - qd_f) + Kp_i (q_des - q) + N_hat_i] + G(q, payload)",
            "weights": "w_i = 1 / (D_i + eps), normalised to sum 1",
            "filter": "qd_f += alpha (qd_measured - qd_f), started at the first measurement",
            "arrays": "row-major",
        },  # fmt: skip
        "n_clusters": t.n_clusters, "k": t.k, "gravity_online": t.gravity_online, "eps": lk.eps,
        "lookup": lk.mode, "n_samples": lk.n_samples,
        "packed": t.symmetric,
        "M_hat": lst(t.packed("M_hat")), "N_hat": lst(t.N_hat), "Kp": lst(t.packed("Kp")), "Kd": lst(t.packed("Kd")),
        "key": {"source": lst(lk.key_source), "low": lst(lk.key_low), "span": lst(lk.key_span),
                "weight": lst(lk.key_weight)},
        "model": {"params_names": ["m_uav", "Ix", "Iy", "Iz", "r0x", "r0y", "r0z", "L1", "m1", "L2", "m2", "g"],
                  "params": lst(t.params)},
        "actuation": {"alloc": lst(t.alloc), "alloc_inv": lst(t.alloc_inv), "thrust_min": t.thrust_min,
                      "thrust_max": t.thrust_max, "joint_torque_max": t.joint_torque_max,
                      "saturation": t.saturation, "alpha": t.alpha},
        "capacities": caps,
        "table_bytes": {s.name: {"double": s.bytes_double, "float": s.bytes_float} for s in sizes},
    }  # fmt: skip
    if lk.mode == "centroids":
        doc["centroids"] = lst(lk.centroids)
    else:
        doc["samples_grid"] = {
            "factors": [lst(v) for v in lk.group_values], "key_group": lst(lk.key_group),
            "key_column": lst(lk.key_column), "strides": lst(lk.group_stride), "labels": lst(lk.labels),
            "label_bits": lk.label_bits, "labels_packed_note": "the C tables pack each label in label_bits bits (little-endian; all ones: none)",
        }  # fmt: skip
    return json.dumps(doc, separators=(",", ":")) + "\n"


def export_tables(t: LawTables, folder: Path, *, meta: dict | None = None, heap: int = DEFAULT_HEAP) -> ExportResult:
    """Write the flight-code folder of a scheduled law.

    Parameters
    ----------
    t : LawTables
        A scheduled law (``kind == "scheduled"``).
    folder : Path
        Created if needed; the four files are overwritten.
    meta : dict, optional
        Provenance recorded in the header comment and the JSON (e.g. config hash).
    heap : int
        Frontier capacity of a samples lookup.

    Returns
    -------
    ExportResult
    """
    if t.kind != "scheduled":
        raise ValueError("only a scheduled law is exported")
    meta = dict(meta or {})
    folder = Path(folder)
    caps = _capacities(t, heap)
    sizes = table_sizes(t)
    files = {
        "aerogs.h": _header(t, caps, meta),
        "aerogs.c": _source(t),
        "example.c": _example(),
        "aerogs_tables.json": _json(t, caps, meta, sizes),
    }
    paths = _write_files(folder, files)
    return ExportResult(folder, paths, sizes, _state_bytes(caps), caps)


def _write_files(folder: Path, files: dict[str, str]) -> list[Path]:
    """Write every file to a temporary name first, then rename them all into place: a
    failed write (a full disk) leaves the previous files as they were, no temporary
    file, and no folder this call created, and is a StorageError naming the file."""
    import os
    import tempfile

    from ..artifacts.store import write_all
    from ..core.errors import StorageError, os_error_message

    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StorageError(os_error_message(exc, "create the export folder", folder)) from None
    temps: dict[Path, str] = {}
    current = folder
    try:
        for name, text in files.items():
            current = folder / name
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=folder)
            temps[current] = tmp
            try:
                os.fchmod(fd, 0o644)
                write_all(fd, text.encode())
                os.fsync(fd)
            finally:
                os.close(fd)
        for final, tmp in temps.items():
            current = final
            os.replace(tmp, final)
    except BaseException as exc:
        for tmp in temps.values():
            Path(tmp).unlink(missing_ok=True)
        if created:
            try:
                folder.rmdir()
            except OSError:
                pass
        if isinstance(exc, OSError):
            raise StorageError(os_error_message(exc, "write", current)) from None
        raise
    return list(temps)


def export_design(cfg, artifacts: Path, out: Path, *, controller: str = "scheduled", heap: int = DEFAULT_HEAP) -> ExportResult:
    """Export a finished design (``artifacts`` folder of ``cfg``) to the folder ``out``.

    Parameters
    ----------
    cfg : Config
    artifacts : Path
        Holds samples.h5, clusters.h5, bounds.h5 and gains.h5.
    out : Path
    controller : str
        A registered controller with C tables (:func:`aerogs_cli.laws.registry.exportable`).
    heap : int
        Frontier capacity of a samples lookup.

    Raises
    ------
    ArtifactError
        A missing or damaged artifact.
    InputError
        An unknown controller, or a lookup the C tables cannot represent.
    """
    from ..core.config import config_to_json
    from ..core.errors import InputError
    from .tables import design_controller, law_tables, read_design_artifacts

    from ..laws.registry import exportable

    if controller not in exportable():
        raise InputError(f"--controller: {controller!r} cannot be exported (it has no C tables; "
                         f"one of {', '.join(exportable())})")  # fmt: skip
    arts = read_design_artifacts(artifacts)
    bc, schedule, labels = design_controller(controller, cfg, arts)
    t = law_tables(bc.controller, cfg.model, saturation=cfg.simulate.saturation, T=bc.T,
                   dt=1.0 / cfg.simulate.control_rate, samples_schedule=schedule, labels=labels)  # fmt: skip
    import hashlib

    meta = {
        "note": f"{controller}: {bc.note}",
        "controller": controller,
        "config_sha256": hashlib.sha256(config_to_json(cfg).encode()).hexdigest(),
        "inputs": {k: str(a.attrs.get("content_sha256", "")) for k, a in arts.items()},
        "control_rate_hz": cfg.simulate.control_rate,
        "filter_T_s": bc.T,
    }
    return export_tables(t, out, meta=meta, heap=heap)
