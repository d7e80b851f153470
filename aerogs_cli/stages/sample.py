"""``sample``: the configuration-space grid and its dynamics -> samples.h5."""

from __future__ import annotations

import numpy as np

from ..artifacts import Dataset
from ..pipeline import Context, StageOutput, StageSpec, register


def build(ctx: Context) -> StageOutput:
    # heavy imports here, so that `aerogs --help` and `status` start fast
    from ..airframe import airframe
    from ..design.sampling import sample

    cfg = ctx.cfg
    s = sample(airframe(cfg), cfg.envelope, cfg.sample, progress=ctx.report)
    lay = s.layout
    env_low, env_high = s.envelope.ranges()
    rate_units = lay.units[lay.velocity_slots]
    datasets = {
        "schedule": Dataset(s.schedule, ", ".join(lay.units), "schedule vectors " + ", ".join(lay.names)),
        "q": Dataset(s.q, ", ".join(lay.coordinate_units), f"generalised coordinates [{', '.join(lay.coordinates)}]"),
        "qd": Dataset(s.qd, ", ".join(rate_units), "generalised velocities"),
        "payload": Dataset(s.payload, "kg, m, m, m", "payload [m_p, a, b, c]"),
        "M": Dataset(s.M, "kg | kg m | kg m^2", "inertia matrix M(q, payload)"),
        "N": Dataset(s.N, "N | N m", "bias forces N = C(q, qd) qd + G(q)"),
        "G": Dataset(s.G, "N | N m", "gravity vector G(q, payload)"),
        "N_center": Dataset(s.N_center, "N | N m", "bias forces at the centre of the velocity box's range (box sampling; N otherwise)"),
        "B": Dataset(s.B, "1 | rad/rad", "input matrix: Q = B(q) u"),
        "velocities": Dataset(s.velocities, ", ".join(rate_units), "the velocity vectors of the grid (first is zero)"),
    }
    attrs = {
        "schedule_names": list(lay.names),
        "schedule_units": list(lay.units),
        "schedule_low": s.schedule_low,
        "schedule_high": s.schedule_high,
        "envelope_low": env_low,
        "envelope_high": env_high,
        "velocity": cfg.sample.velocity,
        "velocity_box": np.asarray(s.envelope.rates, float),
        "n_invalid": int(s.n_invalid),
    }
    summary = [
        ("valid samples", f"{len(s.schedule):,}"),
        ("invalid (dropped)", str(s.n_invalid)),
        ("payloads x velocities x joint points", f"{len(set(map(tuple, s.payload)))} x {len(s.velocities)} x {_joints_text(cfg.sample, lay.m)}"),
        ("velocities", "whole envelope box, by construction" if cfg.sample.velocity == "box" else f"{len(s.velocities)} vectors (paper)"),
        ("M condition number (max)", f"{_max_cond(s.M):.0f}"),
    ]
    return StageOutput(datasets=datasets, attrs=attrs, seed=cfg.sample.seed, summary=summary)


def _joints_text(sc, m: int) -> str:
    if m <= 2:
        return f"{sc.joint_grid}^{m} (grid)" if m != 2 else f"{sc.joint_grid}^2"
    return f"{sc.joint_points} (space-filling design over {m} joints, seed {sc.seed})"


def _max_cond(M) -> float:
    ev = np.linalg.eigvalsh(M)
    return float((ev[:, -1] / ev[:, 0]).max())


SPEC = register(
    StageSpec(
        name="sample",
        filename="samples.h5",
        sections=("model", "airframe", "envelope", "sample"),
        build=build,
        required_datasets=("schedule", "q", "qd", "M", "N", "B", "G"),
        required_attrs=("schedule_names", "schedule_low", "schedule_high", "n_invalid"),
        description="sample the configuration space: M, N, G, B per state",
    )
)
