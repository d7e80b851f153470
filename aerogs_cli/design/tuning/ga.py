"""How it is optimised: a genetic algorithm run on many clusters at once.

Every cluster has its own population and its own random stream
(``numpy.random.default_rng(seed_k)``), so a cluster's result depends only on its seed
and its problem data, never on which other clusters share the batch, the order they
run in, or the number of workers.  Only the evaluation is batched: all clusters'
candidates of a generation go through :meth:`TuningProblem.evaluate` as one array.

Operators (in log-gain space, bounded): binary tournament selection on J, blend
crossover (BLX-0.25) with probability ``crossover_prob`` per pair, Gaussian mutation per
gene with probability ``mutation_prob`` and a step of ``mutation_sigma`` times the gene's
range, clipping to the bounds, and elitism (the ``elite`` best survive unchanged).
The initial population is uniform in log space plus eight structured candidates:
uniform gains ``Kp = wn^2``, ``Kd = 2 zeta wn`` at natural frequencies 5, 10, 20 and
40 rad/s, critically damped (zeta = 1) and overdamped (zeta = 2; clusters whose gamma_m
is close to 1 are feasible only with a flat complementary sensitivity).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .problem import Evaluation, TuningProblem

__all__ = ["MaxGenerations", "BatchGA", "GAResult"]

BLX_ALPHA = 0.25
SEED_WN = (5.0, 10.0, 20.0, 40.0)
SEED_ZETA = (1.0, 2.0)


def seed_candidates(n: int = 6) -> np.ndarray:
    """The structured initial candidates, shape (8, 2 n): ``[ln Kp x n, ln Kd x n]``."""
    return np.array([np.r_[[np.log(w * w)] * n, [np.log(2 * z * w)] * n] for z in SEED_ZETA for w in SEED_WN])


@dataclass(frozen=True)
class MaxGenerations:
    """When to stop: after a fixed number of generations."""

    n_gen: int

    def done(self, gen: int) -> bool:
        return gen >= self.n_gen


@dataclass(frozen=True)
class GAResult:
    """What came out, per cluster.

    Attributes
    ----------
    X : ndarray, shape (k, 2 n)
        Best genes ``[ln Kp, ln Kd]``.
    best : Evaluation
        Its objectives, arrays of shape (k,).
    history : ndarray, shape (n_gen + 1, k)
        Best J after each generation (row 0: initial population).
    n_evaluations : int
        Candidate evaluations per cluster.
    population : ndarray, shape (k, p, 2 n)
        The final population (best first).
    """

    X: np.ndarray
    best: Evaluation
    history: np.ndarray
    n_evaluations: int
    population: np.ndarray


class BatchGA:
    """Genetic algorithm over a batch of independent clusters.

    Parameters
    ----------
    population, elite : int
    crossover_prob, mutation_prob, mutation_sigma : float
        No defaults here: they are :class:`~aerogs_cli.core.config.TuneConfig`'s.
    """

    def __init__(self, population: int, elite: int, crossover_prob: float, mutation_prob: float, mutation_sigma: float):
        self.population = population
        self.elite = elite
        self.crossover_prob = crossover_prob
        self.mutation_prob = mutation_prob
        self.mutation_sigma = mutation_sigma

    def initial(self, problem: TuningProblem, rngs: list[np.random.Generator]) -> np.ndarray:
        k, p, n = problem.n_clusters, self.population, problem.n_var
        U = np.stack([r.uniform(size=(p, n)) for r in rngs]) if k else np.zeros((0, p, n))
        X = problem.xl + U * (problem.xu - problem.xl)
        seeds = seed_candidates(problem.n_axes)
        m = min(len(seeds), p)
        X[:, :m] = np.clip(seeds[:m], problem.xl, problem.xu)
        return X

    def offspring(self, problem: TuningProblem, X: np.ndarray, J: np.ndarray, rngs) -> np.ndarray:
        """Children (k, p - elite, 2 n) from parents X (k, p, 2 n) with fitness J (k, p)."""
        k, p, n = X.shape
        c = p - self.elite
        half = (c + 1) // 2
        draws = [
            (
                r.integers(0, p, size=(2, half, 2)),
                r.uniform(size=half),
                r.uniform(-BLX_ALPHA, 1 + BLX_ALPHA, size=(half, n)),
                r.uniform(size=(2 * half, n)),
                r.standard_normal(size=(2 * half, n)),
            )
            for r in rngs
        ]
        tour = np.stack([d[0] for d in draws])  # (k, 2 parents, half, 2 contenders)
        do_cx = np.stack([d[1] for d in draws]) < self.crossover_prob  # (k, half)
        blend = np.stack([d[2] for d in draws])  # (k, half, n)
        mut_mask = np.stack([d[3] for d in draws]) < self.mutation_prob  # (k, 2 half, n)
        noise = np.stack([d[4] for d in draws])
        rows = np.arange(k)[:, None, None, None]
        Jc = J[rows, tour]  # (k, 2, half, 2)
        winner = np.where(Jc[..., 0] <= Jc[..., 1], tour[..., 0], tour[..., 1])  # (k, 2, half)
        P1 = X[np.arange(k)[:, None], winner[:, 0]]  # (k, half, n)
        P2 = X[np.arange(k)[:, None], winner[:, 1]]
        b = np.where(do_cx[..., None], blend, 1.0)
        C1 = P2 + b * (P1 - P2)
        C2 = P1 + b * (P2 - P1)
        C = np.concatenate([C1, C2], axis=1)
        C = C + mut_mask * noise * self.mutation_sigma * (problem.xu - problem.xl)
        return np.clip(C[:, :c], problem.xl, problem.xu)

    def run(
        self,
        problem: TuningProblem,
        seeds: np.ndarray,
        termination: MaxGenerations,
        progress: Callable[[int, int], None] | None = None,
    ) -> GAResult:
        """Evolve every cluster's population; ``seeds`` (k,) are the clusters' seeds."""
        rngs = [np.random.default_rng(int(s)) for s in seeds]
        X = self.initial(problem, rngs)
        # the search needs J only: the stability margin is computed for the result alone
        ev = problem.evaluate(X, stability=False)
        history = [ev.J.min(axis=1)]
        gen = 0
        n_eval = self.population
        while not termination.done(gen):
            children = self.offspring(problem, X, ev.J, rngs)
            ev_c = problem.evaluate(children, stability=False)
            order = np.argsort(ev.J, axis=1, kind="stable")[:, : self.elite]
            rows = np.arange(problem.n_clusters)[:, None]
            X = np.concatenate([X[rows, order], children], axis=1)
            ev = _concat(ev, order, ev_c)
            gen += 1
            n_eval += children.shape[1]
            history.append(ev.J.min(axis=1))
            if progress is not None:
                progress(gen, termination.n_gen)
        order = np.argsort(ev.J, axis=1, kind="stable")
        rows = np.arange(problem.n_clusters)
        X_best = X[rows, order[:, 0]]
        best = with_stability(problem, ev.take(order[:, 0]), X_best)
        return GAResult(
            X=X_best,
            best=best,
            history=np.asarray(history),
            n_evaluations=n_eval,
            population=X[rows[:, None], order],
        )


def with_stability(problem: TuningProblem, ev: Evaluation, X: np.ndarray) -> Evaluation:
    """``ev`` (arrays of shape (k,)) of the candidates ``X`` (k, 12) with its stability margin filled in."""
    if len(X) == 0:
        return ev
    st = problem.evaluate(X[:, None], stability=True).beta_stability[:, 0]
    return replace(ev, beta_stability=st)


def _concat(ev: Evaluation, order: np.ndarray, ev_c: Evaluation) -> Evaluation:
    rows = np.arange(order.shape[0])[:, None]
    return Evaluation(
        **{
            f: np.concatenate([getattr(ev, f)[rows, order], getattr(ev_c, f)], axis=1)
            for f in ev.__dataclass_fields__
        }
    )
