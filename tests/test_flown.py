"""Flown-state coverage in validate (issue 18, item 3): per flight, the time inside both
calibrated bounds of the cluster the law used, the longest excursion, the flights with any.

Before: the certificate was checked per cluster on fresh envelope states only; nothing said
how long a flight spends outside (38 of 100 paper flights had excursions, one 0.42 s long).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from aerogs_cli.validation.coverage import FlownBounds, flown_inside, longest_run


def _plain_longest(mask) -> int:
    best = run = 0
    for x in mask:
        run = run + 1 if x else 0
        best = max(best, run)
    return best


@pytest.mark.parametrize("seed", range(5))
def test_longest_run_matches_a_plain_loop(seed):
    rng = np.random.default_rng(seed)
    mask = rng.uniform(size=500) < rng.uniform(0.05, 0.9)
    assert longest_run(mask) == _plain_longest(mask)
    assert longest_run(np.zeros(7, bool)) == 0 and longest_run(np.ones(7, bool)) == 7


@pytest.fixture(scope="module")
def design(pipeline):
    from aerogs_cli.artifacts import FILENAMES, read_artifact

    return {st: read_artifact(pipeline / FILENAMES[st], st) for st in ("sample", "cluster", "bound", "tune")}


def test_flown_coverage_is_recomputed_independently_on_a_small_run(design, cert_cfg):
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.design.bounds import member_uncertainty
    from aerogs_cli.airframe import bias_forces, gravity, mass_matrix
    from aerogs_cli.simulation import simulate_batch
    from aerogs_cli.validation.checks import mc_scenarios, monte_carlo

    s, c, b, g = (design[x] for x in ("sample", "cluster", "bound", "tune"))
    built = design_of(s, c, b, g).controller("scheduled", cert_cfg)
    gm, ga = b["gamma_m"], b["gamma_a"]
    form = str(b.attrs["formulation"])
    flown = FlownBounds(cert_cfg.model, c["M_hat"], c["N_hat_velocity"], b["nominal_scale"], gm, ga, form, True)
    v = cert_cfg.validation
    sc = mc_scenarios(cert_cfg, 2, 1.0, v.mc_seed)
    mc = monte_carlo(cert_cfg, built, sc, batch=2, flown=flown)
    assert np.all(mc.flown_steps == 500)

    # independently: the same flights, each step's error computed one state at a time
    sim_cfg = cert_cfg.simulate.model_copy(update=dict(noise_q=v.mc_noise_q, noise_qd=v.mc_noise_qd))
    outs = simulate_batch(cert_cfg.model, built.controller, sc, sim_cfg, noise_seeds=[v.mc_seed + i for i in range(2)],
                          k=max(built.k, 1), T=built.T)  # fmt: skip
    for i, o in enumerate(outs):
        outside = []
        for j in range(0, len(o.q)):
            q, qd, p = o.q[j:j + 1], o.qd[j:j + 1], o.payload[j:j + 1]
            k = o.neighbors[j:j + 1, 0]
            M = mass_matrix(cert_cfg.model, q, p)
            N = bias_forces(cert_cfg.model, q, qd, p) - gravity(cert_cfg.model, q, p)
            if not np.any(qd):
                N = np.zeros_like(N)
            mem = member_uncertainty(M, N, k, c["M_hat"], c["N_hat_velocity"], b["nominal_scale"], names=(form,))
            outside.append(not (mem.dm[form][0] <= gm[k[0]] and mem.da[form][0] <= ga[k[0]]))
        assert mc.flown_outside[i] == sum(outside)
        assert mc.flown_longest[i] == _plain_longest(outside)
    # the vectorised mask equals the loop's on one flight
    o = outs[0]
    assert flown_inside(flown, o.q, o.qd, o.payload, o.neighbors[:, 0]).sum() == 500 - mc.flown_outside[0]


def test_validate_stores_and_reports_flown_coverage(pipeline):
    with h5py.File(pipeline / "validation.h5") as f:
        steps, out = f["flown/steps"][()], f["flown/outside_steps"][()]
        frac, longest = f["flown/inside_fraction"][()], f["flown/longest_excursion"][()]
        assert f["flown/longest_excursion"].attrs["units"] == "s"
        assert np.allclose(frac, 1 - out / steps)
        assert np.all(longest >= 0) and np.all(f["flown/longest_excursion_steps"][()] <= out)
        inside = f.attrs["flown_inside_fraction"]
        assert inside == pytest.approx(1 - out.sum() / steps.sum())
        assert f.attrs["flown_outside_ucb"] >= (out / steps).mean()
        assert f.attrs["flown_flights_with_excursion"] == int((out > 0).sum())
    md = (pipeline / "validation.md").read_text()
    assert "flown states inside both bounds of the cluster used" in md and "empirical Bernstein" in md and "Clopper-Pearson" in md


def test_simulate_stores_the_paper_scenario_flown_coverage(pipeline, design, cert_cfg):
    """simulation.h5 flown/inside: recomputed one step at a time from the logged true states."""
    from aerogs_cli.design.bounds import member_uncertainty
    from aerogs_cli.airframe import bias_forces, gravity, mass_matrix

    c, b = design["cluster"], design["bound"]
    gm, ga = b["gamma_m"], b["gamma_a"]
    form = str(b.attrs["formulation"])
    with h5py.File(pipeline / "simulation.h5") as f:
        inside = f["flown/inside"][()]
        q, qd, p, k = f["q"][()], f["qd"][()], f["payload"][()], f["active_cluster"][()]
        frac, longest = f.attrs["flown_inside_fraction"], f.attrs["flown_longest_excursion_s"]
    mine = []
    for j in range(0, len(q), 7):
        M = mass_matrix(cert_cfg.model, q[j:j + 1], p[j:j + 1])
        N = bias_forces(cert_cfg.model, q[j:j + 1], qd[j:j + 1], p[j:j + 1]) - gravity(cert_cfg.model, q[j:j + 1], p[j:j + 1])
        mem = member_uncertainty(M, N, k[j:j + 1], c["M_hat"], c["N_hat_velocity"], b["nominal_scale"], names=(form,))
        mine.append(bool(mem.dm[form][0] <= gm[k[j]] and mem.da[form][0] <= ga[k[j]]))
    assert list(inside[::7]) == mine
    assert frac == pytest.approx(inside.mean())
    assert longest == pytest.approx(_plain_longest(~inside) / cert_cfg.simulate.control_rate)


class _MC:
    def __init__(self, steps, outside, longest):
        self.flown_steps, self.flown_outside, self.flown_longest = (np.asarray(x, float) for x in (steps, outside, longest))


def test_flight_level_bounds_hold_at_their_confidence():
    from aerogs_cli.stages.validate import _flown_summary

    # no flight leaves: Clopper-Pearson gives 1 - delta^(1/N)
    fs = _flown_summary(_MC(np.full(100, 1000), np.zeros(100), np.zeros(100)), 0.002)
    assert fs["flights_ucb"] == pytest.approx(1 - 0.05 ** (1 / 100))
    assert fs["inside"] == 1.0 and fs["flights"] == 0 and 0 < fs["ucb"] < 0.1
    # coverage over many repeated Monte Carlo draws from a known distribution
    rng = np.random.default_rng(0)
    p_leave, n, reps = 0.3, 100, 400
    miss_t = miss_f = 0
    true_mean = p_leave * 0.055  # a leaving flight spends U(0.01, 0.1) of its time outside
    for _ in range(reps):
        leaves = rng.uniform(size=n) < p_leave
        frac = np.where(leaves, rng.uniform(0.01, 0.1, n), 0.0)
        steps = np.full(n, 1000)
        fs = _flown_summary(_MC(steps, np.round(frac * 1000), np.zeros(n)), 0.002)
        miss_t += fs["ucb"] < true_mean
        miss_f += fs["flights_ucb"] < p_leave
    # at most delta = 5 % misses each (plus three standard errors of 400 repetitions)
    assert miss_t / reps <= 0.083 and miss_f / reps <= 0.083
