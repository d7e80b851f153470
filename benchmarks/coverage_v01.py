"""Envelope coverage of a v0.1 design folder (five velocity vectors, training percentiles).

The "before" column of the coverage table in docs/results.md: the v0.1 paper design
(``aerogs`` 0.1.0 artifacts: samples, clusters, bounds, gains with the ``samples`` lookup)
checked on the same fresh test states and with the same routine as today's ``validate``.

    python benchmarks/coverage_v01.py DESIGN_V01_FOLDER [-c configs/paper.toml]

Writes ``benchmarks/results/coverage_v01.json``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from aerogs_cli.airframe import Airframe, airframe
from aerogs_cli.core.config import load_config
from aerogs_cli.design.constants import ControllerDesign
from aerogs_cli.design.scheduler import ScheduleLookup
from aerogs_cli.robust.frequency import FrequencyGrid
from aerogs_cli.validation.coverage import envelope_coverage
from aerogs_cli.design.sampling import envelope_states
from aerogs_cli.design.tuning import nominal_inertia


@dataclass(frozen=True)
class V01Design:
    """What :func:`envelope_coverage` reads of a design (a v0.1 folder is not a
    :class:`aerogs_cli.design.folder.Design`: its files predate the recorded config)."""

    airframe: Airframe
    law: ControllerDesign
    M_hat_mean: np.ndarray
    N_hat_b: np.ndarray
    nominal_scale: np.ndarray
    gamma_m: np.ndarray
    gamma_a: np.ndarray
    Kp: np.ndarray
    Kd: np.ndarray
    T: float
    e_tol: float
    gravity_online: bool = True


def _read(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        out = {k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}
        out["attrs"] = dict(f.attrs)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design")
    ap.add_argument("-c", "--config", default="configs/paper.toml")
    args = ap.parse_args()
    cfg = load_config(args.config)
    d = Path(args.design)
    s, c, b, g = (_read(d / f) for f in ("samples.h5", "clusters.h5", "bounds.h5", "gains.h5"))
    sc, t, v = cfg.scheduler, cfg.tune, cfg.validation
    lookup = ScheduleLookup(s["attrs"]["schedule_low"], s["attrs"]["schedule_high"], c["schedule_centroids"], np.ones(12),
                            lookup="samples", k=sc.k_neighbors, eps=sc.eps, samples_schedule=s["schedule"],
                            labels=c["labels"], n_candidates=sc.n_candidates)  # fmt: skip
    M_hat = nominal_inertia(c["M_hat"], b["nominal_scale"])
    law = ControllerDesign.from_gains(M_hat, c["N_hat_velocity"], g["Kp"], g["Kd"], formulation="normalized", gravity_online=True)
    design = V01Design(airframe(cfg), law, c["M_hat"], c["N_hat_velocity"], b["nominal_scale"], b["gamma_m"], b["gamma_a"],
                       g["Kp"], g["Kd"], float(g["attrs"]["T"]), float(g["attrs"]["e_tol"]))  # fmt: skip
    states = envelope_states(cfg.envelope, v.envelope_samples, v.envelope_seed)
    cov = envelope_coverage(design, lookup, states, FrequencyGrid.of(t))
    res = {
        "design": str(d),
        "test_states": len(states),
        "inside_m": float((cov.delta_m <= b["gamma_m"][cov.clusters[:, 0]]).mean()),
        "inside_a": float((cov.delta_a <= b["gamma_a"][cov.clusters[:, 0]]).mean()),
        "coverage_inside": cov.coverage_inside,
        "coverage_mu": cov.coverage_mu,
        "coverage_mu_blend": cov.coverage_mu_blend,
    }
    out = Path(__file__).parent / "results" / "coverage_v01.json"
    out.write_text(json.dumps(res, indent=2))
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
