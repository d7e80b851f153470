"""Cost of validate's blended mu bound: bisected to 5 % of the attained value, or only until
it is below 1 (what ``validate`` does since the blend is certified over every weight
vector by ``tune``, issue 18).

    python benchmarks/blended_mu.py DESIGN_FOLDER [--states 300]

Takes the first ``--states`` test states of the folder's ``validation.h5`` and times both in
one process (CPU seconds, one after the other).  Writes ``benchmarks/results/blended_mu.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import h5py
import numpy as np

from aerogs_cli.design.folder import load_design
from aerogs_cli.design.sampling import EnvelopeStates
from aerogs_cli.robust.frequency import FrequencyGrid
from aerogs_cli.validation.coverage import _blended_loop, blended_mu_upper, state_dynamics


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", type=Path)
    ap.add_argument("--states", type=int, default=300)
    args = ap.parse_args()
    d = load_design(args.folder)
    n = args.states
    with h5py.File(args.folder / "validation.h5", "r") as v:
        st = EnvelopeStates(schedule=v["envelope/schedule"][:n], q=v["envelope/q"][:n], qd=v["envelope/qd"][:n],
                            payload=v["envelope/payload"][:n])  # fmt: skip
        clusters, weights = v["envelope/clusters"][:n], v["envelope/weights"][:n]
    M, N = state_dynamics(d.model, st, gravity_online=d.gravity_online)
    Kpb, Kdb, dmb, dab = _blended_loop(d.law, clusters, weights, M, N)
    grid = FrequencyGrid.of(d.cfg.tune)
    out = {"folder": str(args.folder), "states": n}
    for name, rtol in (("rtol_0.05", 0.05), ("below_1", np.inf)):
        t0 = time.process_time()
        mu = blended_mu_upper(Kpb, Kdb, d.T, dmb, dab / d.e_tol, grid, rtol=rtol)
        out[name] = {"cpu_s": time.process_time() - t0, "max_bound": float(mu.max()), "below_1": float((mu < 1).mean())}
    out["ratio"] = out["rtol_0.05"]["cpu_s"] / out["below_1"]["cpu_s"]
    Path("benchmarks/results/blended_mu.json").write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
