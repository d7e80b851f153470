"""Multi-objective mode: NSGA-II (pymoo) per cluster over (rmse, effort), mu as a constraint.

pymoo supplies the algorithm (non-dominated sorting, crowding distance, SBX, polynomial
mutation); each cluster is one pymoo problem whose ``_evaluate`` takes the whole
population as a matrix.  The final point is the Pareto point of smallest J (the
scalar fitness of :class:`~aerogs_cli.design.tuning.problem.TuningProblem`); if no point is
feasible, the final population's smallest J.
"""

from __future__ import annotations

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.problem import Problem
from pymoo.optimize import minimize

from .ga import GAResult, seed_candidates
from .problem import Evaluation, TuningProblem

__all__ = ["ClusterMOProblem", "nsga2_tune"]


class ClusterMOProblem(Problem):
    """One cluster's tuning as a pymoo problem (vectorised evaluation)."""

    def __init__(self, problem: TuningProblem):
        super().__init__(n_var=problem.n_var, n_obj=2, n_ieq_constr=1, xl=problem.xl, xu=problem.xu)
        self.tp = problem

    def _evaluate(self, x, out, *args, **kwargs):
        ev = self.tp.evaluate(np.asarray(x)[None])
        out["F"] = np.column_stack([ev.rmse[0] / self.tp.rmse_ref[0], ev.effort[0]])
        out["G"] = (ev.mu[0] - 1.0 / self.tp.beta_min)[:, None]


def nsga2_tune(problem: TuningProblem, seeds: np.ndarray, population: int, generations: int) -> GAResult:
    """Run NSGA-II on each cluster of ``problem`` (seed ``seeds[k]``)."""
    Xs, evs, hist = [], [], []
    for k in range(problem.n_clusters):
        sub = problem.subset(np.array([k]))
        seedpop = seed_candidates()[:population]
        rng = np.random.default_rng(int(seeds[k]))
        init = problem.xl + rng.uniform(size=(population, problem.n_var)) * (problem.xu - problem.xl)
        init[: len(seedpop)] = np.clip(seedpop, problem.xl, problem.xu)
        algo = NSGA2(pop_size=population, sampling=init)
        res = minimize(ClusterMOProblem(sub), algo, ("n_gen", generations), seed=int(seeds[k]), verbose=False)
        cand = res.opt.get("X") if res.opt is not None and len(res.opt) else res.pop.get("X")
        ev = sub.evaluate(np.atleast_2d(cand)[None])
        i = int(np.argmin(ev.J[0]))
        Xs.append(np.atleast_2d(cand)[i])
        evs.append(ev.take(np.array([i])))
        hist.append(ev.J[0, i])
    best = Evaluation(**{f: np.concatenate([getattr(e, f) for e in evs]) for f in Evaluation.__dataclass_fields__})
    X = np.asarray(Xs)
    return GAResult(
        X=X, best=best, history=np.asarray(hist)[None], n_evaluations=population * (generations + 1), population=X[:, None]
    )
