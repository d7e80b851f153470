"""Closed-loop simulation on the true plant, for one scenario or a batch of them.

The plant is the true model with the true payload (:class:`PinocchioPlant`, articulated
body algorithm, one per scenario), integrated by fixed-step RK4 at ``plant_rate``.  The
controller runs at ``control_rate`` and its inputs ``u`` are held (zero-order hold) over
the control period; within it the generalised force ``Q = B(q(t)) u (+ disturbance)``
follows the attitude.  Options: seeded sensor noise, a measurement delay, a declared
payload that lags or differs from the true one, an external disturbance, saturation.

A batch of scenarios (same duration and rates) is simulated in lock step: the
controller, the actuation and the RK4 arithmetic are vectorised over scenarios, and the
plant is evaluated per scenario.  Every row is computed independently, so a scenario's
log does not depend on the batch it ran in.  A diverged scenario is frozen and reported
while the others go on.

Logged at the control rate: row i holds the true state at ``t_i`` and the inputs applied
on ``[t_i, t_i+1)``, so replaying ``u[i]`` from state i reaches state i + 1.
"""

from __future__ import annotations

import time as _time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..core.config import ModelConfig, ScenarioConfig, SimulateConfig
from ..airframe.actuation import Actuation
from ..core.errors import DivergenceError, InputError
from ..core.registry import Registry
from ..design.online import ControlLaw, FlightController
from ..airframe import as_airframe
from ..design.schedule import PAPER_JOINTS
from .scenario import payload_at, reference

__all__ = ["SimulationResult", "BatchInputs", "batch_inputs", "disturbance_vector", "divergence", "simulate", "simulate_batch", "ENGINES",
           "Engine"]


@dataclass(frozen=True)
class SimulationResult:
    """Logged closed-loop run (n control steps, k blended clusters).

    Attributes
    ----------
    t : (n,) s
    q, qd, q_des, qd_des : (n, dof)  (dof = 4 + arm joints; 6 for the paper)
    u : (n, dof)  inputs as applied, N and N m
    Q : (n, dof)  generalised force B(q) u at t_i, N and N m
    disturbance : (n, dof)  external generalised force on [t_i, t_i+1)
    payload, payload_declared : (n, 4)
    rotor_thrust : (n, rotors) N
    neighbors : (n, k) int; weights : (n, k)
    saturated : (n,) bool
    compute_time : (n,) s  controller + actuation wall time per step (per scenario in a batch)
    engine : {"compiled", "python"}  the engine that ran (the compiled loop runs the laws it implements)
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
    engine: str = "python"


def simulate(
    model: ModelConfig,
    controller,
    scenario: ScenarioConfig,
    cfg: SimulateConfig,
    *,
    k: int,
    T: float,
    progress: Callable[[str, int, int], None] | None = None,
    engine: str | None = None,
) -> SimulationResult:
    """Run one scenario in closed loop.

    Parameters
    ----------
    controller : ControlLaw
        ``controller.batch(q, qd, q_des, qd_des, qdd_des, payload) -> Command`` on
        (B, 6) arrays (:class:`aerogs_cli.design.online.ControlLaw`).
    k : int
        Number of clusters the controller reports per step (for the log's shape).
    T : float
        Time constant of the velocity filter, s (the tuned derivative filter).
    engine : {"compiled", "python"}, optional
        Overrides ``cfg.engine`` (a law that declares the Python engine only).

    Raises
    ------
    DivergenceError
        A non-finite state, or a tracking error above ``cfg.divergence_error``.
    """
    out = simulate_batch(model, controller, [scenario], cfg, noise_seeds=[cfg.noise_seed], k=k, T=T, progress=progress,
                         engine=engine)[0]  # fmt: skip
    if isinstance(out, DivergenceError):
        raise out
    return out


@dataclass(frozen=True)
class BatchInputs:
    """Everything a closed-loop batch needs, computed once (B scenarios, n control steps).

    Attributes
    ----------
    n, sub : int
        Control steps; RK4 steps per control step.
    dt_c, h : float
        Control period and RK4 step, s.
    t : (n,) s
    q_des, qd_des, qdd_des : (B, n + 1, dof)
        References (one extra row for the last divergence check).
    pay_true, pay_decl : (B, n, 4)
    dist : (n, dof)
    noise_q, noise_qd : (B, n, dof)
    x_q, x_qd : (B, dof)
        Initial state.
    """

    n: int
    sub: int
    dt_c: float
    h: float
    t: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    qdd_des: np.ndarray
    pay_true: np.ndarray
    pay_decl: np.ndarray
    dist: np.ndarray
    noise_q: np.ndarray
    noise_qd: np.ndarray
    x_q: np.ndarray
    x_qd: np.ndarray


def disturbance_vector(cfg: SimulateConfig, n: int) -> np.ndarray:
    """``simulate.disturbance`` for ``n`` coordinates, (n,): all zeros stand for none at any n.

    Raises
    ------
    InputError
        A non-zero disturbance with other than ``n`` values.
    """
    d = np.asarray(cfg.disturbance, float)
    if len(d) == n:
        return d
    if not np.any(d):
        return np.zeros(n)
    raise InputError(f"simulate.disturbance: {len(d)} values for an airframe with n = {n} coordinates")


def batch_inputs(scenarios: list[ScenarioConfig], cfg: SimulateConfig, noise_seeds: list[int],
                 joints: tuple[str, ...] = PAPER_JOINTS) -> BatchInputs:  # fmt: skip
    """References, payloads, disturbance, seeded noise and initial states of a batch, for
    an airframe with the arm joints ``joints`` (the paper's by default)."""
    B = len(scenarios)
    durations = {round(s.duration * cfg.control_rate) for s in scenarios}
    if len(durations) != 1:
        raise InputError("a batch of scenarios must share one duration")
    n = durations.pop()
    dt_c = 1.0 / cfg.control_rate
    sub = int(round(cfg.plant_rate / cfg.control_rate))
    h = dt_c / sub
    t = np.arange(n) * dt_c

    refs = [reference(s, np.r_[t, n * dt_c], joints) for s in scenarios]
    q_des = np.stack([r[0] for r in refs])  # (B, n + 1, dof): one extra row for the last check
    qd_des = np.stack([r[1] for r in refs])
    qdd_des = np.stack([r[2] for r in refs])
    pay_true = np.stack([payload_at(s, t) for s in scenarios])  # (B, n, 4)
    pay_decl = np.stack([payload_at(s, t, lag=cfg.declared_lag, mass_scale=cfg.declared_mass_scale) for s in scenarios])
    dof = q_des.shape[-1]
    dist = np.zeros((n, dof))
    if cfg.disturbance_end > cfg.disturbance_start:  # read only then (the stage contract's conditional read)
        dist[(t >= cfg.disturbance_start) & (t < cfg.disturbance_end)] = disturbance_vector(cfg, dof)
    noise_q = np.empty((B, n, dof))
    noise_qd = np.empty((B, n, dof))
    for b, seed in enumerate(noise_seeds):
        rng = np.random.default_rng(seed)
        noise_q[b] = rng.standard_normal((n, dof)) * cfg.noise_q
        noise_qd[b] = rng.standard_normal((n, dof)) * cfg.noise_qd
    x_q = q_des[:, 0].copy()
    x_qd = np.stack([qd_des[b, 0] if s.initial == "reference" else np.zeros(dof) for b, s in enumerate(scenarios)])
    return BatchInputs(n, sub, dt_c, h, t, q_des, qd_des, qdd_des, pay_true, pay_decl, dist, noise_q, noise_qd, x_q, x_qd)


def divergence(i: int, dt_c: float, q: np.ndarray, qd: np.ndarray, err: np.ndarray) -> DivergenceError:
    """The error for a run whose state after step ``i`` (logged q, qd at step i) failed."""
    last = np.concatenate([q, qd])
    e = np.where(np.isfinite(err), err, np.inf)
    worst = int(np.argmax(e))
    t_next = (i + 1) * dt_c
    return DivergenceError(
        f"simulation diverged at t = {t_next:.3f} s (error {e[worst]:.3g} in coordinate {worst}; "
        f"last finite state q = {np.array2string(last[: len(q)], precision=3)})",
        time=t_next,
        state=last,
    )


@dataclass(frozen=True)
class Engine:
    """A closed loop other than this module's Python one.

    Attributes
    ----------
    supports : callable
        ``supports(controller) -> bool``: whether it can run this law.
    run : callable
        ``run(model, controller, inputs, cfg, *, k, T, progress)``, the signature and
        results of :func:`simulate_batch` after its inputs are computed.
    """

    supports: Callable
    run: Callable


#: Closed-loop engines by ``simulate.engine`` name, besides ``python`` (this module's
#: loop); the compiled one registers itself (:mod:`aerogs_cli.flight.closed_loop`).
ENGINES: Registry = Registry("simulation engine")


def simulate_batch(
    model: ModelConfig,
    controller,
    scenarios: list[ScenarioConfig],
    cfg: SimulateConfig,
    *,
    noise_seeds: list[int],
    k: int,
    T: float,
    progress: Callable[[str, int, int], None] | None = None,
    engine: str | None = None,
) -> list[SimulationResult | DivergenceError]:
    """Run B scenarios in lock step; returns, per scenario, its log or its divergence.

    ``cfg.engine == "compiled"`` (or ``engine``, which overrides it) runs plant and law
    in C instead (same results to rounding, scenarios in parallel threads;
    :mod:`aerogs_cli.flight.closed_loop` registers it in :data:`ENGINES`) for the
    project's laws; any other controller runs in this Python loop.  Each result records
    the engine that ran it.

    Raises
    ------
    TypeError
        ``controller`` is not a :class:`aerogs_cli.design.online.ControlLaw`.
    """
    if not isinstance(controller, ControlLaw):
        raise TypeError(f"{type(controller).__name__} is not a ControlLaw (no batch(q, qd, q_des, qd_des, qdd_des, payload))")
    af = as_airframe(model)
    inp = batch_inputs(scenarios, cfg, noise_seeds, tuple(af.names[4:]))
    impl = ENGINES.get(engine or getattr(cfg, "engine", "python"))
    if impl is not None and impl.supports(controller):
        return impl.run(model, controller, inp, cfg, k=k, T=T, progress=progress)
    B = len(scenarios)
    n, dt_c, sub, h, t = inp.n, inp.dt_c, inp.sub, inp.h, inp.t
    q_des, qd_des, qdd_des = inp.q_des, inp.qd_des, inp.qdd_des
    pay_true, pay_decl, dist, noise_q, noise_qd = inp.pay_true, inp.pay_decl, inp.dist, inp.noise_q, inp.noise_qd

    if hasattr(controller, "flight_controller"):  # a C law brings its own step (filter, law, actuation)
        fc = controller.flight_controller(saturation=cfg.saturation, T=T, dt=dt_c)
    else:
        fc = FlightController(controller, Actuation(af, saturation=cfg.saturation), T, dt_c)
    plants = [af.plant() for _ in range(B)]
    pay_changed = np.ones((B, n), dtype=bool)  # the true payload is set where it changes
    pay_changed[:, 1:] = (pay_true[:, 1:] != pay_true[:, :-1]).any(axis=2)
    x_q, x_qd = inp.x_q.copy(), inp.x_qd.copy()

    log_q, log_qd, log_u, log_Q = (np.zeros((B, n, af.n)) for _ in range(4))
    log_thrust = np.zeros((B, n, af.rotors.count))
    log_nb = np.zeros((B, n, k), dtype=np.int64)
    log_w = np.zeros((B, n, k))
    log_sat = np.zeros((B, n), dtype=bool)
    log_ct = np.zeros((B, n))
    alive = np.ones(B, dtype=bool)
    failures: dict[int, DivergenceError] = {}
    delay: deque = deque(maxlen=cfg.delay_steps + 1)
    every = max(1, n // 100)

    for i in range(n):
        rows = np.flatnonzero(alive)
        if len(rows) == 0:
            break
        for b in rows[pay_changed[rows, i]]:
            plants[b].set_payload(pay_true[b, i])  # sampled at the control rate, as logged
        log_q[rows, i], log_qd[rows, i] = x_q[rows], x_qd[rows]
        # measurement: noise, then delay; the flight controller filters the velocity
        delay.append((x_q + noise_q[:, i], x_qd + noise_qd[:, i]))
        mq, mqd = delay[0]
        t0 = _time.perf_counter()
        st = fc.step_batch(mq, mqd, q_des[:, i], qd_des[:, i], qdd_des[:, i], pay_decl[:, i], rows=rows)
        log_ct[rows, i] = (_time.perf_counter() - t0) / len(rows)
        u = st.u
        log_u[rows, i], log_thrust[rows, i], log_sat[rows, i] = u, st.rotor_thrusts, st.saturated
        log_Q[rows, i] = af.generalized_force(x_q[rows], u)
        m = st.clusters.shape[1]
        if m:
            log_nb[rows, i, :m], log_w[rows, i, :m] = st.clusters, st.weights
        for j, b in enumerate(rows):  # RK4 with u held, per scenario's plant
            x_q[b], x_qd[b] = plants[b].integrate(x_q[b], x_qd[b], u[j], dist[i], h, sub)
        xq, xqd = x_q[rows], x_qd[rows]
        err = np.abs(xq - q_des[rows, i + 1])
        finite = np.isfinite(xq).all(axis=1) & np.isfinite(xqd).all(axis=1)
        bad = ~finite | (err.max(axis=1) > cfg.divergence_error)
        for j in np.flatnonzero(bad):
            b = rows[j]
            failures[b] = divergence(i, dt_c, log_q[b, i], log_qd[b, i], err[j])
            alive[b] = False
        if progress is not None and (i % every == 0 or i == n - 1):
            progress("simulate", i + 1, n)
    out: list[SimulationResult | DivergenceError] = []
    for b in range(B):
        if b in failures:
            out.append(failures[b])
            continue
        out.append(SimulationResult(
            t=t, q=log_q[b], qd=log_qd[b], q_des=q_des[b, :n], qd_des=qd_des[b, :n], u=log_u[b], Q=log_Q[b],
            disturbance=dist, payload=pay_true[b], payload_declared=pay_decl[b], rotor_thrust=log_thrust[b],
            neighbors=log_nb[b], weights=log_w[b], saturated=log_sat[b], compute_time=log_ct[b],
        ))  # fmt: skip
    return out
