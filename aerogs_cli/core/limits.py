"""Resource limits, checked before a stage starts work.

A config can be valid field by field and still ask for more than a machine can give
(a 10^9 s scenario, a sweep of 10^5 clusters over 10^6 samples).  :func:`check_resources`
estimates, from the config alone, the work and the memory each stage needs and refuses
with one line naming the fields, before anything is read or written.

The estimates are deliberately coarse (within a small factor of what the stages
allocate); the limits are far above the paper's setup (79,821 samples, K = 350, 30 s
runs).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .config import Config, arm_joint_count, sample_count
from .errors import InputError

__all__ = ["ResourceLimitError", "Estimate", "estimate", "memory_budget", "check_resources", "MAX_STEPS", "MAX_SAMPLE_K"]

#: Largest number of plant (RK4) steps one stage may take.
MAX_STEPS = 2 * 10**9
#: Largest samples x clusters product of one K-Means fit.
MAX_SAMPLE_K = 2 * 10**9


class ResourceLimitError(InputError):
    """A config asks for more work or memory than the limits allow (exit 2)."""


@dataclass(frozen=True)
class Estimate:
    """What a stage would need: peak memory (bytes), plant steps, and which fields drive it."""

    memory: float
    steps: float
    sample_k: float
    fields: str


def memory_budget() -> float:
    """Half of this machine's physical memory, bytes (8 GiB if it cannot be read)."""
    try:
        return 0.5 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 8 * 2.0**30


def _k(cfg: Config) -> int:
    return cfg.elbow.k_max if cfg.cluster.k == "elbow" else int(cfg.cluster.k)


def estimate(cfg: Config, stage: str) -> Estimate:
    """Coarse resource needs of ``stage`` under ``cfg``."""
    n = sample_count(cfg.sample, arm_joint_count(cfg) or 2)
    K = _k(cfg)
    per_sample = 8 * 110 * 3  # schedule, q, qd, M, N, G, B, payload and temporaries, float64
    sim, sc = cfg.simulate, cfg.scenario
    row = 8 * (80 + 2 * cfg.scheduler.k_neighbors)  # one stored control step of a run
    if stage == "sample":
        return Estimate(n * per_sample, 0, 0, "sample.joint_grid^2 x payloads (x sample.n_velocities)")
    if stage == "elbow":
        e = cfg.elbow
        mem = n * per_sample + e.n_jobs * (n * e.k_max * 8 * 2 + n * 36 * 8 * 3)
        return Estimate(mem, 0, n * e.k_max, "samples x elbow.k_max")
    if stage == "cluster":
        return Estimate(n * per_sample + n * K * 16, 0, n * K, "samples x cluster.k")
    if stage == "bound":
        b = cfg.bound
        cal = min(b.calibration_batch, b.calibration_max)
        # box bound: 1.7 kB of quadratic-form coefficients per member in chunks of 20,000;
        # calibration: one batch of states at a time (M, its inverse, N, temporaries)
        return Estimate(n * per_sample + 20_000 * 1728 * 3 + cal * 8 * 400, 0, 0, "samples, bound.calibration_batch")
    if stage == "tune":
        t = cfg.tune
        grid = max(t.n_grid, 400) + 6 * max(t.n_resonance, 9) + 8 * max(t.n_peaks, 5)
        mem = max(t.chunk, K) * t.population * grid * 6 * 16 * 3
        return Estimate(mem, 0, 0, "cluster.k x tune.population x tune.n_grid")
    if stage == "validate":
        v = cfg.validation
        steps = v.mc_scenarios * v.mc_duration * sim.plant_rate
        batch = min(25, max(1, v.mc_scenarios)) * v.mc_duration * sim.control_rate * row * v.n_jobs
        mem = n * per_sample + v.envelope_samples * 8 * 400 + batch
        return Estimate(mem, steps, 0, "validate.mc_scenarios x validate.mc_duration x simulate.plant_rate")
    if stage == "simulate":
        runs = len(sim.compare) if sim.comparison else 1
        steps = runs * sc.duration * sim.plant_rate
        mem = n * per_sample + 2 * sc.duration * sim.control_rate * row
        return Estimate(mem, steps, 0, "scenario.duration x simulate.plant_rate")
    return Estimate(0, 0, 0, "")


def _size(b: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if b < 1024 or unit == "PiB":
            return f"{b:.3g} {unit}"
        b /= 1024
    return f"{b:.3g} B"


def check_resources(cfg: Config, stages) -> None:
    """Refuse a config whose stages would exceed the limits, before any work.

    Parameters
    ----------
    cfg : Config
    stages : iterable of str
        The stages about to run.

    Raises
    ------
    ResourceLimitError
        One line naming the stage, the estimate, the limit and the fields that drive it.
    """
    budget = memory_budget()
    for stage in stages:
        est = estimate(cfg, stage)
        if est.sample_k > MAX_SAMPLE_K:
            raise ResourceLimitError(
                f"{stage}: {est.fields} = {est.sample_k:.3g} exceeds the limit {MAX_SAMPLE_K:.0e}; reduce them"
            )
        if est.steps > MAX_STEPS:
            raise ResourceLimitError(
                f"{stage}: {est.fields} = {est.steps:.3g} plant steps exceeds the limit {MAX_STEPS:.0e}; reduce them"
            )
        if est.memory > budget:
            raise ResourceLimitError(
                f"{stage} would need about {_size(est.memory)} of memory ({est.fields}), more than the "
                f"{_size(budget)} allowed (half of this machine's memory); reduce them"
            )
