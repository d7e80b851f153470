"""Per-cluster robust PD tuning.

Kept apart as in pymoo: what is optimised (:mod:`.problem`), how (:mod:`.ga`, the
batched GA, and :mod:`.nsga`, NSGA-II via pymoo), when to stop (:class:`MaxGenerations`),
and what came out (:class:`TuneResult`).  :func:`tune` runs the clusters in chunks,
in parallel, with a checkpoint per finished chunk.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..config import TuneConfig
from ..execution import Executor, LocalExecutor
from .checkpoint import Checkpoints
from .ga import BatchGA, GAResult, MaxGenerations
from .problem import Evaluation, TuningProblem, effort_weight, nominal_inertia
from .step import closed_loop_poles, step_metrics

__all__ = [
    "TuningProblem",
    "nominal_inertia",
    "effort_weight",
    "Evaluation",
    "BatchGA",
    "MaxGenerations",
    "GAResult",
    "TuneResult",
    "make_problem",
    "tune",
    "final_evaluation",
    "final_choice",
    "step_metrics",
    "closed_loop_poles",
    "FINAL_GRID",
    "GLOBAL_SEED_OFFSET",
]

#: Frequency grid of the reported mu/beta (denser than the search grid).
FINAL_GRID = dict(n_grid=400, n_res=9, n_peaks=5)

#: Seed offset of the global model's (K = 1) tuning, apart from every cluster's ``seed + k``.
GLOBAL_SEED_OFFSET = 1_000_003


@dataclass(frozen=True)
class TuneResult:
    """Tuned gains and their certificates, per cluster.

    Attributes
    ----------
    Kp, Kd : ndarray, shape (K, 6)
    final : Evaluation
        Objectives re-evaluated on :data:`FINAL_GRID`, arrays of shape (K,).
    history : ndarray, shape (n_gen + 1, K)
        Best J per generation during the search (GA); one row for NSGA-II.
    resumed_chunks : int
        Chunks taken from checkpoints.
    """

    Kp: np.ndarray
    Kd: np.ndarray
    final: Evaluation
    history: np.ndarray
    resumed_chunks: int


def make_problem(cfg: TuneConfig, gamma_m, gamma_a, W, grid: dict | None = None) -> TuningProblem:
    """The tuning problem of ``cfg`` for clusters with the given bounds and effort weights."""
    g = dict(n_grid=cfg.n_grid, n_res=cfg.n_resonance, n_peaks=cfg.n_peaks, w_min=cfg.w_min, w_max=cfg.w_max)
    if grid:
        g.update(grid)
    return TuningProblem(
        gamma_m, gamma_a, W,
        kp_bounds=cfg.kp_bounds, kd_bounds=cfg.kd_bounds, T=cfg.T, e_tol=cfg.e_tol,
        beta_min=cfg.beta_min, horizon=cfg.horizon, a1=cfg.a1, a2=cfg.a2, a3=cfg.a3,
        reference_wn=cfg.reference_wn, grid=g, margin=cfg.search_margin,
    )  # fmt: skip


def _run_chunk(idx: np.ndarray, *, problem: TuningProblem, cfg: TuneConfig) -> dict[str, np.ndarray]:
    """Search the clusters ``idx`` (one work item of :func:`tune`); cluster k uses ``cfg.seed + k``."""
    sub = problem.subset(idx)
    seeds = cfg.seed + idx
    if cfg.method == "ga":
        algo = BatchGA(cfg.population, cfg.elite, cfg.crossover_prob, cfg.mutation_prob, cfg.mutation_sigma)
        res = algo.run(sub, seeds, MaxGenerations(cfg.generations))
    else:
        from .nsga import nsga2_tune  # here: pymoo (and scipy.spatial) take a while to import

        res = nsga2_tune(sub, seeds, cfg.population, cfg.generations)
    return {"X": res.X, "history": res.history, "population": res.population}


def tune(
    cfg: TuneConfig,
    problem: TuningProblem,
    *,
    checkpoint_root: Path | None = None,
    key: str = "",
    progress: Callable[[str, int, int], None] | None = None,
    executor: Executor | None = None,
) -> TuneResult:
    """Tune every cluster of ``problem``; cluster k uses seed ``cfg.seed + k``.

    Chunks of ``cfg.chunk`` clusters are the work items of ``executor`` (by default
    ``cfg.n_jobs`` local worker processes); each finished chunk is checkpointed under
    ``checkpoint_root`` (when given) as soon as it arrives, so an interrupted run
    resumes.  The result does not depend on the executor, its workers or ``chunk``.
    """
    K = problem.n_clusters
    chunks = [np.arange(i, min(i + cfg.chunk, K)) for i in range(0, K, cfg.chunk)]
    ckpt = Checkpoints(checkpoint_root, key)
    done: dict[int, dict] = {}
    for i, idx in enumerate(chunks):
        data = ckpt.load(idx)
        if data is not None:
            done[i] = data
    resumed = len(done)
    todo = [i for i in range(len(chunks)) if i not in done]
    executor = executor if executor is not None else LocalExecutor()
    results = executor.imap(_run_chunk, [chunks[i] for i in todo], shared={"problem": problem, "cfg": cfg},
                            n_jobs=cfg.n_jobs, task="tune", progress=progress, done=resumed, total=len(chunks))  # fmt: skip
    for j, data in results:
        i = todo[j]
        ckpt.save(chunks[i], data)
        done[i] = data
    population = np.concatenate([done[i]["population"] for i in range(len(chunks))])
    history = np.concatenate([done[i]["history"] for i in range(len(chunks))], axis=1)
    X, final = final_choice(problem, population)
    Kp, Kd = TuningProblem.gains(X)
    return TuneResult(Kp=Kp, Kd=Kd, final=final, history=history, resumed_chunks=resumed)


def _dense(problem: TuningProblem) -> TuningProblem:
    """The problem on :data:`FINAL_GRID` without the search margin (a new object)."""
    return problem.with_grid(FINAL_GRID, margin=0.0)


def final_evaluation(problem: TuningProblem, X: np.ndarray) -> Evaluation:
    """Objectives of one candidate per cluster (K, 12) on the dense :data:`FINAL_GRID`."""
    return _dense(problem).evaluate(X[:, None]).take(np.zeros(len(X), dtype=int))


def final_choice(problem: TuningProblem, population: np.ndarray) -> tuple[np.ndarray, Evaluation]:
    """The final population's best candidate by J on the dense grid (no margin).

    Parameters
    ----------
    population : ndarray, shape (K, p, 12)

    Returns
    -------
    X : ndarray, shape (K, 12)
    final : Evaluation with arrays of shape (K,)
    """
    ev = _dense(problem).evaluate(population)
    best = np.argmin(ev.J, axis=1)
    return population[np.arange(len(best)), best], ev.take(best)
