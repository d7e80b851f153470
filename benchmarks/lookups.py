"""Compare the scheduler's three lookups on a finished design: calibration and coverage.

For each lookup (``dynamics``, ``samples``, ``centroids``) the design's training bounds
(``bounds.h5`` ``gamma_*_train``) are calibrated on the same held-out envelope states as
the bound stage does, then checked on a fresh test set (validate's seed): how far the
calibration had to inflate the bounds, how many clusters stay certifiable at all
(calibrated gamma_m < 1), and the share of test states inside both calibrated bounds of
their top-1 cluster.

    python benchmarks/lookups.py -c configs/paper.toml [--artifacts artifacts/paper]

Writes ``benchmarks/results/lookups.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from aerogs_cli.artifacts import read_artifact
from aerogs_cli.design.calibration import calibrate
from aerogs_cli.core.config import load_config
from aerogs_cli.core.registry import LOOKUPS
from aerogs_cli.design.scheduler import ScheduleLookup
from aerogs_cli.validation.coverage import state_uncertainty
from aerogs_cli.pipeline import default_artifacts_dir
from aerogs_cli.design.sampling import envelope_states

OUT = Path(__file__).parent / "results"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-c", "--config", default="configs/paper.toml")
    ap.add_argument("--artifacts", default=None)
    args = ap.parse_args()
    cfg = load_config(args.config)
    folder = Path(args.artifacts) if args.artifacts else default_artifacts_dir(args.config)
    s, c, b = (read_artifact(folder / f, st) for f, st in (("samples.h5", "sample"), ("clusters.h5", "cluster"), ("bounds.h5", "bound")))
    bc, v, sc = cfg.bound, cfg.validation, cfg.scheduler
    gravity_online = bc.bias == "gravity"
    N_hat_b = c["N_hat_velocity"] if gravity_online else c["N_hat"]
    gm_t, ga_t, scale = b["gamma_m_train"], b["gamma_a_train"], b["nominal_scale"]
    K = len(gm_t)
    low, high = np.asarray(s.attrs["schedule_low"], float), np.asarray(s.attrs["schedule_high"], float)
    test = envelope_states(cfg.envelope, v.envelope_samples, v.envelope_seed)
    kw = dict(formulation=bc.formulation, gravity_online=gravity_online)
    rows = []
    for name in LOOKUPS:
        t0 = time.perf_counter()
        lk = ScheduleLookup(low, high, c["schedule_centroids"], sc.weights, lookup=name, k=1, eps=sc.eps,
                            samples_schedule=s["schedule"], labels=c["labels"], n_candidates=sc.n_candidates)  # fmt: skip

        def scores(i, lk=lk):
            st = envelope_states(cfg.envelope, bc.calibration_batch, (bc.calibration_seed, i))
            k = lk.nearest(st.schedule)
            dm, da = state_uncertainty(cfg.model, st, k, c["M_hat"], N_hat_b, scale, **kw)
            return k, dm / gm_t[k], da / ga_t[k]

        cal = calibrate(scores, K, alpha=bc.alpha, delta=bc.delta, batch=bc.calibration_batch, max_states=bc.calibration_max)
        gm, ga = gm_t * cal.m.factor, ga_t * cal.a.factor
        kt = lk.nearest(test.schedule)
        dm, da = state_uncertainty(cfg.model, test, kt, c["M_hat"], N_hat_b, scale, **kw)
        rows.append({
            "lookup": name,
            "calibration_states": cal.n_states,
            "under_calibrated": int(len(cal.under_calibrated)),
            "factor_m_median": float(np.median(cal.m.factor)),
            "factor_m_max": float(cal.m.factor.max()),
            "factor_a_max": float(cal.a.factor.max()),
            "gamma_m_cal_median": float(np.median(gm)),
            "gamma_m_cal_max": float(gm.max()),
            "clusters_gamma_m_ge_1": int((gm >= 1).sum()),
            "test_inside_train": float(((dm <= gm_t[kt]) & (da <= ga_t[kt])).mean()),
            "test_inside_calibrated": float(((dm <= gm[kt]) & (da <= ga[kt])).mean()),
            "seconds": time.perf_counter() - t0,
        })  # fmt: skip
    OUT.mkdir(exist_ok=True)
    (OUT / "lookups.json").write_text(json.dumps({"config": args.config, "K": K, "test_states": len(test), "rows": rows}, indent=2))
    lines = [
        f"# Scheduler lookups compared ({args.config}, K = {K}, {len(test):,} test states)",
        "",
        "`python benchmarks/lookups.py -c " + args.config + "`",
        "",
        "| lookup | calibration states | factor m median / max | calibrated gamma_m median / max | clusters gamma_m >= 1 | test inside training bounds | test inside calibrated bounds |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['lookup']} | {r['calibration_states']:,} | {r['factor_m_median']:.3f} / {r['factor_m_max']:.3f} | "
            f"{r['gamma_m_cal_median']:.3f} / {r['gamma_m_cal_max']:.3f} | {r['clusters_gamma_m_ge_1']} | "
            f"{100 * r['test_inside_train']:.2f} % | {100 * r['test_inside_calibrated']:.2f} % |"
        )
    (OUT / "lookups.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
