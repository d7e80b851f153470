"""The JSON form of an export's tables (``aerogs_tables.json``): every table and constant
of the law with its conventions, for targets other than C (:mod:`.export` writes it)."""

from __future__ import annotations

import json

import numpy as np

from .._version import __version__
from .tables import LawTables

__all__ = ["law_json"]


def law_json(t: LawTables, caps: dict, meta: dict, sizes: list, bt=None, *, schema: int) -> str:
    """The JSON text of the tables ``t`` (``sizes``: :class:`~.export.TableSize` rows,
    ``bt``: the bounded lookup's tables, ``schema``: the export's schema version)."""
    lk = t.lookup
    n = t.n
    S = 2 * n

    def lst(a):
        return np.asarray(a).tolist()

    joints = ["eps1", "eps2"] if n == 6 else [f"j{i + 1}" for i in range(n - 4)]
    q_names = ["z", "phi", "theta", "psi", *joints]
    doc = {
        "schema": "aerogs-law-tables",
        "schema_version": schema,
        "aerogs_version": __version__,
        "meta": meta,
        "n": n,
        "conventions": {
            "q": q_names, "units": "SI (m, rad, kg, N, N m, s)",
            "schedule": [*joints, *(f"{x}_dot" for x in q_names), "m_p", "a", "b", "c"],
            "key_sources": f"0-{S - 1} schedule, {S}-{S + 2} payload central inertia m(b^2+c^2)/12, m(a^2+c^2)/12, "
                           f"m(a^2+b^2)/12, {S + 3}-{S + 6} sqrt of m_p and of those inertias",
            "packed": f"M_hat, Kp, Kd: if packed, each row holds the {n * (n + 1) // 2} upper-triangle entries "
                      "(i <= j, row by row)",
            "law": "Q = sum_i w_i [M_hat_i qdd_des + Kd_i (qd_des - qd_f) + Kp_i (q_des - q) + N_hat_i] + G(q, payload)"
                   if t.kind == "scheduled" else
                   "Q = M(q) (qdd_des + kd (qd_des - qd_f) + kp (q_des - q)) + N(q, qd_f), declared payload",
            "weights": "w_i = 1 / (D_i + eps), normalised to sum 1; then, if blend_cap is given, the weights after the "
                       "nearest (cluster c) are scaled down to sum at most blend_cap[c] and w_1 = 1 - their sum",
            "filter": "qd_f += alpha (qd_measured - qd_f), started at the first measurement",
            "arrays": "row-major",
        },  # fmt: skip
        "law": t.kind,
        "n_clusters": t.n_clusters, "k": t.k, "gravity_online": t.gravity_online,
        "packed": t.symmetric,
        "M_hat": lst(t.packed("M_hat")), "N_hat": lst(t.N_hat), "Kp": lst(t.packed("Kp")), "Kd": lst(t.packed("Kd")),
        "blend_cap": None if t.blend_cap is None else lst(t.blend_cap),
        "model": {"params_names": ["m_uav", "Ix", "Iy", "Iz", "r0x", "r0y", "r0z", "L1", "m1", "L2", "m2", "g"],
                  "params": lst(t.params)},
        "actuation": {"alloc": lst(t.alloc), "alloc_inv": lst(t.alloc_inv), "thrust_min": t.thrust_min,
                      "thrust_max": t.thrust_max, "joint_torque_max": t.joint_torque_max,
                      "joint_torque_limits": None if t.joint_torque_limits is None else lst(t.joint_torque_limits),
                      "saturation": t.saturation, "alpha": t.alpha},
        "capacities": caps,
        "table_bytes": {s.name: {"double": s.bytes_double, "float": s.bytes_float} for s in sizes},
    }  # fmt: skip
    if t.kind == "computed-torque":
        doc["computed_torque"] = {"kp": t.ct_gains[0], "kd": t.ct_gains[1]}
    if t.model is not None:  # the C layout of aerogs_model (inertia about each joint origin)
        doc["model_tables"] = {k: lst(v) for k, v in t.model.flat().items()} | {"names": list(t.model.names)}
    if lk is None:
        return json.dumps(doc, separators=(",", ":")) + "\n"
    doc.update({"eps": lk.eps, "lookup": lk.mode, "n_samples": lk.n_samples,
                "key": {"source": lst(lk.key_source), "low": lst(lk.key_low), "span": lst(lk.key_span),
                        "weight": lst(lk.key_weight)}})  # fmt: skip
    if lk.over_centroids:
        doc["centroids"] = lst(lk.centroids)
    else:
        doc["samples_grid"] = {
            "factors": [lst(v) for v in lk.group_values], "key_group": lst(lk.key_group),
            "key_column": lst(lk.key_column), "strides": lst(lk.group_stride), "labels": lst(lk.labels),
            "label_bits": lk.label_bits, "labels_packed_note": "the C tables pack each label in label_bits bits (little-endian; all ones: none)",
        }  # fmt: skip
    if bt is not None and hasattr(bt, "box"):
        doc["tree_lookup"] = {
            "node": lst(bt.node), "box": lst(bt.box), "slice_factor": bt.slice_factor, "slice_labels": lst(bt.slice_labels),
            "note": "docs/flight-code-target.md: factor 0 (the joint points) in leaf order; node i = (first, count): a leaf's "
                    "points, or count 0 and the children first, first + 1; box[i] = the smallest, then the largest value of "
                    "each joint column over its points; slice_labels[p * slices + s] is the label of point p in slice s",
        }  # fmt: skip
    elif bt is not None:
        doc["bounded_lookup"] = {
            "n_joint_factors": bt.n_joint_factors, "slice_factor": bt.slice_factor,
            "slice_radius2": lst(bt.radius2), "key_box_low": lst(bt.key_box_low), "key_box_high": lst(bt.key_box_high),
            "slice_of_value": lst(bt.slice_of_value), "slice_stride": lst(bt.joint_stride),
            "slice_labels": lst(bt.slice_labels),
            "note": "docs/flight-code-target.md: slice_of_value maps each value of the slice factor to its slice group (same labels); the k-th distinct cluster of group s is nearer than sqrt(slice_radius2[s]) "
                    "to every key inside the box",
        }  # fmt: skip
    return json.dumps(doc, separators=(",", ":")) + "\n"
