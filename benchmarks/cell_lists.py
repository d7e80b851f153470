"""How long would candidate lists per cell of the key space be (the structure issue 21 suggests)?

For a cell (a box of the weighted normalised key space), a training sample can be left
out of the cell's list only if, for every key in the cell, its own cluster has a sample
certainly nearer or ``k`` other clusters have one (nearest-largest distance from the box
below the sample's smallest distance from the box): the lists below keep every other
sample, so they are the shortest lists that rule of thumb allows.  Cubic cells of side
``h`` in the joint columns and ``h_p`` in the payload columns, centred at random keys of
the box, on a finished design (the paper design: 6-D dynamics key, 79,821 samples,
K = 350, k = 4).  Writes ``benchmarks/results/cell_lists.md``.

Usage: ``python benchmarks/cell_lists.py [--artifacts artifacts/paper] [--cells 20]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aerogs_cli.design.folder import load_design  # noqa: E402
from aerogs_cli.flight import law_tables  # noqa: E402
from aerogs_cli.airframe import airframe  # noqa: E402

OUT = ROOT / "benchmarks" / "results"
SIDES = ((0.01, 0.01), (0.05, 0.01), (0.1, 0.01), (0.05, 0.05), (0.1, 0.05), (0.1, 0.1), (0.2, 0.05), (0.05, 0.2))


def cell_list(z, lab, n_clusters, k, lo, hi):
    """Indices of the samples the rule keeps for the box [lo, hi]."""
    far = np.maximum((z - lo) ** 2, (z - hi) ** 2).sum(axis=1)
    near = (np.maximum(np.maximum(lo - z, z - hi), 0.0) ** 2).sum(axis=1)
    per = np.full(n_clusters, np.inf)
    np.minimum.at(per, lab, far)
    kth = np.partition(per, k - 1)[k - 1]
    return np.flatnonzero(near <= np.minimum(per[lab], kth))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--artifacts", type=Path, default=ROOT / "artifacts" / "paper")
    ap.add_argument("--cells", type=int, default=20)
    args = ap.parse_args()
    design = load_design(args.artifacts)
    cfg = design.config
    bc = design.controller("scheduled")
    s, c = design.artifacts["sample"], design.artifacts["cluster"]
    t = law_tables(bc.controller, airframe(cfg), saturation=cfg.simulate.saturation, T=bc.T,
                   dt=1.0 / cfg.simulate.control_rate, samples_schedule=np.asarray(s["schedule"], float),
                   labels=np.asarray(c["labels"]))  # fmt: skip
    lk = t.lookup
    sizes = lk.group_size
    idx = np.indices(sizes).reshape(len(sizes), -1).T
    keep = lk.labels >= 0
    idx, lab = idx[keep], lk.labels[keep].astype(np.int64)
    z = np.concatenate([lk.group_values[g][idx[:, g]] for g in range(len(sizes))], axis=1)
    joint = np.array([lk.group_values[lk.key_group[j]].shape[1] == 1 for j in range(z.shape[1])])
    lo0, hi0 = z.min(axis=0), z.max(axis=0)
    rng = np.random.default_rng(0)
    rows = []
    for hj, hp in SIDES:
        h = np.where(joint, hj, hp)
        lens = [len(cell_list(z, lab, lk.n_clusters, lk.k, c0 - h / 2, c0 + h / 2))
                for c0 in rng.uniform(lo0, hi0, (args.cells, len(h)))]  # fmt: skip
        cells = float(np.prod((hi0 - lo0) / h))
        rows.append((hj, hp, int(np.median(lens)), int(max(lens)), cells))
        print(rows[-1], flush=True)
    lines = ["# Candidate lists per cell of the key space (paper design)", "",
             f"Command: `python benchmarks/cell_lists.py --artifacts {args.artifacts} --cells {args.cells}`; "
             f"{len(z):,} samples, {z.shape[1]}-D key, K = {lk.n_clusters}, k = {lk.k}; {args.cells} cells per size "
             "at random centres in the key box.", "",
             "| cell side, joint / payload columns (key units) | samples kept, median / max | cells to tile the box |",
             "|---|---|---|"]  # fmt: skip
    for hj, hp, med, mx, cells in rows:
        lines.append(f"| {hj:g} / {hp:g} | {med:,} / {mx:,} | {cells:.2g} |")
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "cell_lists.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
