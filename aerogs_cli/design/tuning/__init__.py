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

from ...core.config import TuneConfig
from ...execution import Executor, LocalExecutor
from ...robust.frequency import FrequencyGrid
from .checkpoint import Checkpoints
from .ga import BatchGA, GAResult, MaxGenerations, with_stability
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
    "certified_mu",
    "step_metrics",
    "closed_loop_poles",
    "FINAL_GRID",
    "GLOBAL_SEED_OFFSET",
]

#: Frequency grid of the reported mu/beta (denser than the search grid): the search grid's
#: ends with these counts (:meth:`FrequencyGrid.with_`).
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


def make_problem(cfg: TuneConfig, gamma_m, gamma_a, W) -> TuningProblem:
    """The tuning problem of ``cfg`` for clusters with the given bounds and effort weights."""
    return TuningProblem(
        gamma_m, gamma_a, W,
        kp_bounds=cfg.kp_bounds, kd_bounds=cfg.kd_bounds, T=cfg.T, e_tol=cfg.e_tol,
        beta_min=cfg.beta_min, horizon=cfg.horizon, a1=cfg.a1, a2=cfg.a2, a3=cfg.a3,
        reference_wn=cfg.reference_wn, grid=FrequencyGrid.of(cfg), margin=cfg.search_margin,
    )  # fmt: skip


#: Fewest clusters of a work item when a chunk is split (:func:`_work_items`).
MIN_ITEM = 8


def _run_chunk(idx: np.ndarray, *, problem: TuningProblem, cfg: TuneConfig) -> dict[str, np.ndarray]:
    """Search the clusters ``idx`` and take their final choice (one work item of :func:`tune`);
    cluster k uses ``cfg.seed + k``."""
    sub = problem.subset(idx)
    seeds = cfg.seed + idx
    if cfg.method == "ga":
        algo = BatchGA(cfg.population, cfg.elite, cfg.crossover_prob, cfg.mutation_prob, cfg.mutation_sigma)
        res = algo.run(sub, seeds, MaxGenerations(cfg.generations))
    else:
        from .nsga import nsga2_tune  # here: pymoo (and scipy.spatial) take a while to import

        res = nsga2_tune(sub, seeds, cfg.population, cfg.generations)
    X, final = final_choice(sub, res.population)
    out = {"X": res.X, "history": res.history, "population": res.population, "final_X": X}
    out.update({f"final_{f}": getattr(final, f) for f in _FIELDS})
    return out


_FIELDS = tuple(Evaluation.__dataclass_fields__)


def _merge(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The result of a chunk from the results of its consecutive pieces."""
    return {name: np.concatenate([p[name] for p in parts], axis=1 if name == "history" else 0) for name in parts[0]}


def _work_items(chunks: list[np.ndarray], todo: list[int], workers: int) -> list[tuple[int, np.ndarray]]:
    """``(chunk, clusters)`` work items for the chunks ``todo`` on ``workers`` workers.

    ``n`` equal chunks on ``w`` workers leave workers idle in the last round unless ``w``
    divides ``n``: the last ``n mod w`` chunks are each split in ``w`` pieces (of at least
    :data:`MIN_ITEM` clusters), queued after the whole chunks, so every worker gets the
    same share.  Whole chunks stay whole: a search has a fixed cost per item.
    """
    r = len(todo) % workers if workers > 1 else 0
    whole, split = todo[: len(todo) - r], todo[len(todo) - r :]
    items = [(i, chunks[i]) for i in whole]
    for i in split:
        n_pieces = max(1, min(workers, len(chunks[i]) // MIN_ITEM))
        items += [(i, piece) for piece in np.array_split(chunks[i], n_pieces)]
    return items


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

    Chunks of ``cfg.chunk`` clusters are searched by ``executor`` (by default
    ``cfg.n_jobs`` local worker processes), each in one work item or a few (so that
    every worker stays busy to the end, :func:`_work_items`); each chunk is checkpointed under
    ``checkpoint_root`` (when given) as soon as it is finished, so an interrupted run
    resumes, and ``progress`` counts chunks.  The final choice of every cluster
    (:func:`final_choice`) is made with its search, on the worker.  The result does not
    depend on the executor, its workers or ``chunk``: every cluster's search and choice
    depend on its own data and seed only.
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
    if progress is not None:
        progress("tune", resumed, len(chunks))
    if todo:
        executor = executor if executor is not None else LocalExecutor()
        items = _work_items(chunks, todo, executor.workers(cfg.n_jobs))
        n_parts = {i: sum(1 for c, _ in items if c == i) for i in todo}
        pieces: dict[int, dict[int, dict]] = {i: {} for i in todo}
        results = executor.imap(_run_chunk, [piece for _, piece in items], shared={"problem": problem, "cfg": cfg},
                                n_jobs=cfg.n_jobs, task="tune")  # fmt: skip
        for j, data in results:
            i = items[j][0]
            pieces[i][j] = data
            if len(pieces[i]) == n_parts[i]:
                parts = pieces.pop(i)
                merged = _merge([parts[m] for m in sorted(parts)])
                ckpt.save(chunks[i], merged)
                done[i] = merged
                if progress is not None:
                    progress("tune", len(done), len(chunks))
    for i in range(len(chunks)):
        if "final_X" not in done[i]:  # a checkpoint of a version that chose in the parent
            X, final = final_choice(problem.subset(chunks[i]), done[i]["population"])
            done[i] = {**done[i], "final_X": X, **{f"final_{f}": getattr(final, f) for f in _FIELDS}}
    history = np.concatenate([done[i]["history"] for i in range(len(chunks))], axis=1)
    X = np.concatenate([done[i]["final_X"] for i in range(len(chunks))])
    final = Evaluation(**{f: np.concatenate([done[i][f"final_{f}"] for i in range(len(chunks))]) for f in _FIELDS})
    Kp, Kd = TuningProblem.gains(X)
    return TuneResult(Kp=Kp, Kd=Kd, final=final, history=history, resumed_chunks=resumed)


def certified_mu(problem: TuningProblem, Kp: np.ndarray, Kd: np.ndarray):
    """Proven upper bound of each cluster's ``sup_w mu`` (all frequencies, not a grid) on
    :data:`FINAL_GRID`, :func:`aerogs_cli.robust.certified.certified_peak_mu`."""
    from ...robust.certified import certified_peak_mu

    g = problem.grid.with_(**FINAL_GRID)
    return certified_peak_mu(Kp, Kd, problem.T, problem.gamma_m, problem.gamma_a / problem.e_tol, **g.options())


def _dense(problem: TuningProblem) -> TuningProblem:
    """The problem on :data:`FINAL_GRID` without the search margin (a new object)."""
    return problem.with_grid(problem.grid.with_(**FINAL_GRID), margin=0.0)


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
    dense = _dense(problem)
    ev = dense.evaluate(population, stability=False)
    best = np.argmin(ev.J, axis=1)
    X = population[np.arange(len(best)), best]
    return X, with_stability(dense, ev.take(best), X)
