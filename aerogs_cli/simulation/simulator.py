"""Closed-loop simulation on the true plant.

The plant is the true model with the true payload (:class:`PinocchioPlant`, articulated
body algorithm), integrated by fixed-step RK4 at ``plant_rate``.  The controller runs
at ``control_rate`` and its inputs ``u`` are held (zero-order hold) over the control
period; within it the generalised force ``Q = B(q(t)) u (+ disturbance)`` follows the
attitude.  Options: seeded sensor noise, a measurement delay, a declared payload that
lags or differs from the true one, an external disturbance, saturation.

Logged at the control rate: row i holds the true state at ``t_i`` and the inputs applied
on ``[t_i, t_i+1)``, so replaying ``u[i]`` from state i reaches state i + 1.
"""

from __future__ import annotations

import time as _time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..config import ModelConfig, ScenarioConfig, SimulateConfig
from ..control.controllers import Actuation
from ..errors import DivergenceError
from ..model import PinocchioPlant, generalized_force
from .scenario import payload_at, reference

__all__ = ["SimulationResult", "simulate"]


@dataclass(frozen=True)
class SimulationResult:
    """Logged closed-loop run (n control steps, k blended clusters).

    Attributes
    ----------
    t : (n,) s
    q, qd, q_des, qd_des : (n, 6)
    u : (n, 6)  inputs as applied, N and N m
    Q : (n, 6)  generalised force B(q) u at t_i, N and N m
    disturbance : (n, 6)  external generalised force on [t_i, t_i+1)
    payload, payload_declared : (n, 4)
    rotor_thrust : (n, 4) N
    neighbors : (n, k) int; weights : (n, k)
    saturated : (n,) bool
    compute_time : (n,) s  controller + actuation wall time per step
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    u: np.ndarray
    Q: np.ndarray
    disturbance: np.ndarray
    payload: np.ndarray
    payload_declared: np.ndarray
    rotor_thrust: np.ndarray
    neighbors: np.ndarray
    weights: np.ndarray
    saturated: np.ndarray
    compute_time: np.ndarray


def simulate(
    model: ModelConfig,
    controller: Callable,
    scenario: ScenarioConfig,
    cfg: SimulateConfig,
    *,
    k: int,
    T: float,
    progress: Callable[[str, int, int], None] | None = None,
) -> SimulationResult:
    """Run one scenario in closed loop.

    Parameters
    ----------
    controller : callable
        ``controller(q, qd, q_des, qd_des, qdd_des, payload) -> Command``.
    k : int
        Number of clusters the controller reports per step (for the log's shape).
    T : float
        Time constant of the velocity filter, s (the tuned derivative filter).

    Raises
    ------
    DivergenceError
        A non-finite state, or a tracking error above ``cfg.divergence_error``.
    """
    dt_c = 1.0 / cfg.control_rate
    sub = int(round(cfg.plant_rate / cfg.control_rate))
    h = dt_c / sub
    n = int(round(scenario.duration * cfg.control_rate))
    t = np.arange(n) * dt_c
    q_des, qd_des, qdd_des = reference(scenario, t)
    q_des_next = np.vstack([q_des[1:], reference(scenario, [n * dt_c])[0]])
    pay_true = payload_at(scenario, t)
    pay_decl = payload_at(scenario, t, lag=cfg.declared_lag, mass_scale=cfg.declared_mass_scale)
    dist = np.zeros((n, 6))
    if cfg.disturbance_end > cfg.disturbance_start:
        on = (t >= cfg.disturbance_start) & (t < cfg.disturbance_end)
        dist[on] = cfg.disturbance
    rng = np.random.default_rng(cfg.noise_seed)
    noise_q = rng.standard_normal((n, 6)) * cfg.noise_q
    noise_qd = rng.standard_normal((n, 6)) * cfg.noise_qd
    alpha = 1.0 - np.exp(-dt_c / T)  # exact discretisation of 1/(T s + 1)

    plant = PinocchioPlant(model)
    act = Actuation(model, saturation=cfg.saturation)

    x_q = q_des[0].copy()
    x_qd = qd_des[0].copy() if scenario.initial == "reference" else np.zeros(6)
    log = {name: np.zeros((n, 6)) for name in ("q", "qd", "u", "Q")}
    thrust_log = np.zeros((n, 4))
    nb_log = np.zeros((n, k), dtype=np.int64)
    w_log = np.zeros((n, k))
    sat_log = np.zeros(n, dtype=bool)
    ct_log = np.zeros(n)
    delay: deque = deque(maxlen=cfg.delay_steps + 1)
    qd_filt = None
    every = max(1, n // 100)

    def accel(qv, qdv, u, d):
        Q = generalized_force(qv, u) + d
        return plant.forward_dynamics(qv, qdv, Q)

    for i in range(n):
        if i == 0 or not np.array_equal(pay_true[i], pay_true[i - 1]):
            plant.set_payload(pay_true[i])  # the true payload is sampled at the control rate, as logged
        log["q"][i], log["qd"][i] = x_q, x_qd
        # measurement: noise, then delay
        delay.append((x_q + noise_q[i], x_qd + noise_qd[i]))
        mq, mqd = delay[0]
        qd_filt = mqd.copy() if qd_filt is None else qd_filt + alpha * (mqd - qd_filt)
        t0 = _time.perf_counter()
        cmd = controller(mq, qd_filt, q_des[i], qd_des[i], qdd_des[i], pay_decl[i])
        a = act(mq, cmd.Q)
        ct_log[i] = _time.perf_counter() - t0
        u = a.u
        log["u"][i], thrust_log[i], sat_log[i] = u, a.thrusts, a.saturated
        log["Q"][i] = generalized_force(x_q, u)
        m = len(cmd.clusters)
        if m:
            nb_log[i, :m], w_log[i, :m] = cmd.clusters, cmd.weights
        d = dist[i]
        for _ in range(sub):  # RK4 with u held
            k1v = accel(x_q, x_qd, u, d)
            k2q = x_qd + 0.5 * h * k1v
            k2v = accel(x_q + 0.5 * h * x_qd, k2q, u, d)
            k3q = x_qd + 0.5 * h * k2v
            k3v = accel(x_q + 0.5 * h * k2q, k3q, u, d)
            k4q = x_qd + h * k3v
            k4v = accel(x_q + h * k3q, k4q, u, d)
            x_q = x_q + h / 6.0 * (x_qd + 2.0 * k2q + 2.0 * k3q + k4q)
            x_qd = x_qd + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        t_next = (i + 1) * dt_c
        err = np.abs(x_q - q_des_next[i])
        if not (np.isfinite(x_q).all() and np.isfinite(x_qd).all()) or err.max() > cfg.divergence_error:
            last = np.concatenate([log["q"][i], log["qd"][i]])
            worst = int(np.argmax(np.where(np.isfinite(err), err, np.inf)))
            raise DivergenceError(
                f"simulation diverged at t = {t_next:.3f} s (error {err[worst]:.3g} in coordinate {worst}; "
                f"last finite state q = {np.array2string(last[:6], precision=3)})",
                time=t_next,
                state=last,
            )
        if progress is not None and (i % every == 0 or i == n - 1):
            progress("simulate", i + 1, n)
    return SimulationResult(
        t=t, q=log["q"], qd=log["qd"], q_des=q_des, qd_des=qd_des, u=log["u"], Q=log["Q"],
        disturbance=dist, payload=pay_true, payload_declared=pay_decl, rotor_thrust=thrust_log,
        neighbors=nb_log, weights=w_log, saturated=sat_log, compute_time=ct_log,
    )  # fmt: skip
