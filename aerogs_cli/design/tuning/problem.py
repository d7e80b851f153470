"""What is optimised: the per-cluster PD tuning problem, evaluated in batches.

A candidate is 12 genes, ``x = [ln Kp_1..6, ln Kd_1..6]``.  For cluster k,

    J = a1 * rmse / rmse_ref_k + a2 * effort / effort_ref_k + a3 * max(0, mu - 1/beta_min)

where rmse and effort are the exact unit-step metrics of the nominal loop over the
horizon (:mod:`.step`), effort weighted by ``W_k`` (``tau^T tau = v^T W_k v``), and mu is
the peak over frequency of the closed-form structured singular value with the
cluster's bounds (:func:`aerogs_cli.robust.peak_mu`).  The reference values are those
of the reference design (uniform, critically damped gains at ``reference_wn``) on the
same cluster, so both performance terms are of order one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..formulations import formulation as _formulation
from ...robust import FrequencyGrid, peak_mu
from .step import step_metrics

__all__ = ["Evaluation", "TuningProblem", "nominal_inertia", "effort_weight"]


def nominal_inertia(M_hat: np.ndarray, nominal_scale: np.ndarray) -> np.ndarray:
    """The nominal inertia that tuning and the controller use: member mean times scale, (K, 6, 6)."""
    return np.asarray(M_hat, float) * np.asarray(nominal_scale, float)[:, None, None]


def effort_weight(M_hat: np.ndarray, formulation: str) -> np.ndarray:
    """``W`` (K, 6, 6) with ``tau^T tau = v^T W v``, the formulation's (e.g. ``M_hat`` for
    ``normalized``, tau = R v; ``M_hat^2`` for ``paper``, tau = M_hat v)."""
    return _formulation(formulation).effort_weight(M_hat)


@dataclass(frozen=True)
class Evaluation:
    """Objectives of a batch of candidates; every array has the batch shape (k, p).

    Attributes
    ----------
    rmse : unit-step RMSE (x units for a unit step)
    effort : mean effort divided by the reference design's
    effort_raw : mean ``||tau||^2`` (N^2 and N^2 m^2 mixed, as tau is)
    mu : peak structured singular value over frequency
    beta_stability : ``1 / (gamma_m sup_w max_i |a_i|)``
    violation : ``max(0, mu - (1 - margin)/beta_min)``
    J : scalar fitness (minimised)
    """

    rmse: np.ndarray
    effort: np.ndarray
    effort_raw: np.ndarray
    mu: np.ndarray
    beta_stability: np.ndarray
    violation: np.ndarray
    J: np.ndarray

    def take(self, idx: np.ndarray) -> "Evaluation":
        """Select one candidate per cluster: ``idx`` (k,) -> arrays of shape (k,)."""
        rows = np.arange(len(idx))
        return Evaluation(**{f: getattr(self, f)[rows, idx] for f in self.__dataclass_fields__})


@dataclass(frozen=True, eq=False)
class TuningProblem:
    """The tuning problem of a set of clusters: constants only, changed with
    :func:`dataclasses.replace` (as :meth:`subset` does).

    Parameters
    ----------
    gamma_m, gamma_a : ndarray, shape (k,)
        Cluster bounds in the driving formulation (1; the formulation's ``a_units``).
    W : ndarray, shape (k, 6, 6)
        Effort weights.
    kp_bounds, kd_bounds : (float, float)
        Gain ranges, 1/s^2 and 1/s.
    T, e_tol, beta_min, horizon : float
        Derivative filter time constant (s), error tolerance, required margin, step horizon (s).
    a1, a2, a3 : float
    reference_wn : float
        Natural frequency of the reference design, rad/s.
    grid : FrequencyGrid
        Where :func:`peak_mu` looks for the peak.
    margin : float
        The constraint is ``mu <= (1 - margin) / beta_min`` (0 for the reported values).
    rmse_ref, effort_ref : ndarray, shape (k,), optional
        Step metrics of the reference design on each cluster; computed when omitted.

    Attributes
    ----------
    xl, xu : ndarray, shape (12,)
        Gene bounds (log gains).
    """

    n_var = 12

    gamma_m: np.ndarray
    gamma_a: np.ndarray
    W: np.ndarray
    kp_bounds: tuple[float, float]
    kd_bounds: tuple[float, float]
    T: float
    e_tol: float
    beta_min: float
    horizon: float
    a1: float
    a2: float
    a3: float
    reference_wn: float
    grid: FrequencyGrid
    margin: float = 0.0
    rmse_ref: np.ndarray | None = None
    effort_ref: np.ndarray | None = None
    xl: np.ndarray = field(init=False, repr=False)
    xu: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        def put(name, value):  # normalising the arguments of a frozen instance
            object.__setattr__(self, name, value)

        for name in ("gamma_m", "gamma_a", "W"):
            put(name, np.asarray(getattr(self, name), float))
        for name in ("T", "e_tol", "beta_min", "horizon", "a1", "a2", "a3", "reference_wn", "margin"):
            put(name, float(getattr(self, name)))
        put("kp_bounds", tuple(float(v) for v in self.kp_bounds))
        put("kd_bounds", tuple(float(v) for v in self.kd_bounds))
        put("xl", np.log(np.r_[[self.kp_bounds[0]] * 6, [self.kd_bounds[0]] * 6]))
        put("xu", np.log(np.r_[[self.kp_bounds[1]] * 6, [self.kd_bounds[1]] * 6]))
        if self.rmse_ref is None or self.effort_ref is None:
            wn = self.reference_wn
            ref_kp = np.full((len(self.gamma_m), 6), wn**2)
            ref_kd = np.full((len(self.gamma_m), 6), 2.0 * wn)
            rmse_ref, effort_ref = step_metrics(ref_kp, ref_kd, self.T, self.horizon, self.W)
            put("rmse_ref", rmse_ref)
            put("effort_ref", effort_ref)

    @property
    def n_clusters(self) -> int:
        return len(self.gamma_m)

    def subset(self, idx: np.ndarray) -> "TuningProblem":
        """The problem restricted to the clusters ``idx`` (k',) (same options, same references)."""
        return replace(self, **{n: getattr(self, n)[idx] for n in ("gamma_m", "gamma_a", "W", "rmse_ref", "effort_ref")})

    def with_grid(self, grid: FrequencyGrid, margin: float) -> "TuningProblem":
        """The same problem on another frequency grid and margin."""
        return replace(self, grid=grid, margin=margin)

    @staticmethod
    def gains(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Genes (..., 12) -> (Kp (..., 6), Kd (..., 6))."""
        G = np.exp(X)
        return G[..., :6], G[..., 6:]

    def evaluate(self, X: np.ndarray, stability: bool = True) -> Evaluation:
        """Evaluate candidates ``X`` of shape (k, p, 12) (one row of candidates per cluster).

        ``stability=False`` leaves ``beta_stability`` nan (J does not use it) and skips its
        peak search; every other objective is the same.
        """
        Kp, Kd = self.gains(X)
        rmse, effort_raw = step_metrics(Kp, Kd, self.T, self.horizon, self.W[:, None])
        pk = peak_mu(
            Kp, Kd, self.T, self.gamma_m[:, None], (self.gamma_a / self.e_tol)[:, None], **self.grid.options(),
            stability=stability,
        )
        effort = effort_raw / self.effort_ref[:, None]
        violation = np.maximum(0.0, pk.mu_peak - (1.0 - self.margin) / self.beta_min)
        J = self.a1 * rmse / self.rmse_ref[:, None] + self.a2 * effort + self.a3 * violation
        return Evaluation(rmse, effort, effort_raw, pk.mu_peak, pk.beta_stab, violation, J)
