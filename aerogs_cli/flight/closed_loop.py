"""The compiled closed loop: plant (RK4 on the generated M, N, or on ABA over an airframe's
model tables) and law in C, one scenario per call, scenarios in parallel threads (every C
call releases the GIL).

Step for step the loop of :func:`aerogs_cli.simulation.simulate_batch`: the same
references, payloads, seeded noise and delay (:class:`BatchInputs`, computed once in
Python), the law at the control rate with zero-order hold, RK4 at the plant rate, the
same divergence test.  It differs from the Python/Pinocchio loop only by rounding
(generated path: forward dynamics by a Cholesky solve instead of the articulated-body
algorithm, gravity from the generated expressions instead of Pinocchio; table path:
ABA and RNEA in C over the model tables).
"""

from __future__ import annotations

import os
import weakref
from concurrent.futures import ThreadPoolExecutor, as_completed
from typing import Callable

import numpy as np

from ..core.config import ModelConfig, SimulateConfig
from ..core.errors import DivergenceError
from ..laws.base import ComputedTorque, ScheduledController
from ..simulation.simulator import ENGINES, BatchInputs, Engine, SimulationResult, divergence
from .law import CDesign
from .model_tables import ModelTables
from .tables import law_tables

__all__ = ["simulate_compiled", "c_design_for", "supports"]

_DESIGNS: "weakref.WeakKeyDictionary[object, dict]" = weakref.WeakKeyDictionary()


def c_design_for(controller, model: ModelConfig, *, saturation: bool, T: float, dt: float,
                 model_tables: ModelTables | None = None) -> CDesign:  # fmt: skip
    """The double-precision C design of a Python law, built once per law and settings.

    ``model_tables``: the airframe's tables, so that gravity online, computed torque and
    the plant run the C rigid-body algorithms over them; None: the paper airframe's
    generated dynamics.
    """
    law = getattr(controller, "python_law", controller)
    per = _DESIGNS.setdefault(law, {})
    key = (model, bool(saturation), float(T), float(dt), None if model_tables is None else id(model_tables))
    if key not in per:
        lookup = law.lookup if isinstance(law, ScheduledController) else None
        schedule, labels = (None, None) if lookup is None else lookup.training
        tables = law_tables(law, model, saturation=saturation, T=T, dt=dt, samples_schedule=schedule, labels=labels,
                            model_tables=model_tables)  # fmt: skip
        per[key] = (CDesign(tables), model_tables)  # the tables kept alive: their id is in the key
    return per[key][0]


def supports(controller) -> bool:
    """Whether the compiled loop can run this law (the project's scheduled and computed-torque laws)."""
    return isinstance(getattr(controller, "python_law", controller), (ScheduledController, ComputedTorque))


def _threads(B: int) -> int:
    """Scenario threads: ``$AEROGS_THREADS``, else the work item's thread budget (all the
    host's cores outside an executor map), at most one per scenario."""
    from ..execution import thread_budget

    env = os.environ.get("AEROGS_THREADS")
    n = int(env) if env else thread_budget()
    return max(1, min(B, n))


def simulate_compiled(
    model: ModelConfig,
    controller,
    inp: BatchInputs,
    cfg: SimulateConfig,
    *,
    k: int,
    T: float,
    progress: Callable[[str, int, int], None] | None = None,
    model_tables: ModelTables | None = None,
    design: CDesign | None = None,
) -> list[SimulationResult | DivergenceError]:
    """Run the scenarios of ``inp`` in C; returns, per scenario, its log or its divergence.

    Parameters
    ----------
    controller : ScheduledController or ComputedTorque (or a C wrapper of one)
    inp : BatchInputs
    cfg : SimulateConfig
    k : int
        Columns of the cluster log.
    T : float
        Velocity filter time constant, s.
    model_tables : ModelTables, optional
        Plant (ABA), gravity online and computed torque from the C rigid-body algorithms
        over these tables; default: the paper airframe's generated dynamics.
    design : CDesign, optional
        A prepared C design (law, actuation and model tables) to fly instead of the one
        built from ``controller`` and ``model`` (an airframe with its own rotors and
        limits); ``controller`` then only names the law kind.

    Raises
    ------
    CompilerError
        The runtime library cannot be built.
    """
    if design is None:
        design = c_design_for(controller, model, saturation=cfg.saturation, T=T, dt=inp.dt_c,
                              model_tables=model_tables)  # fmt: skip
    rt = design.runtime
    ffi, lib = rt.ffi, rt.lib
    tab = design.tables
    B, n = len(inp.x_q), inp.n
    c = ffi.new("ag_sim_config *")
    c.n_steps, c.substeps, c.h = n, inp.sub, inp.h
    c.delay_steps, c.divergence_error = cfg.delay_steps, cfg.divergence_error
    c.law = 1 if tab.kind == "computed-torque" else 0
    c.ct_kp, c.ct_kd = tab.ct_gains
    c.k_log = k
    dist = np.ascontiguousarray(inp.dist)
    done = [0]

    def run(b: int):
        arrays = {
            "q0": inp.x_q[b], "qd0": inp.x_qd[b], "q_des": inp.q_des[b], "qd_des": inp.qd_des[b],
            "qdd_des": inp.qdd_des[b], "pay_true": inp.pay_true[b], "pay_decl": inp.pay_decl[b],
            "noise_q": inp.noise_q[b], "noise_qd": inp.noise_qd[b],
        }  # fmt: skip
        a = {name: np.ascontiguousarray(v, dtype=float) for name, v in arrays.items()}
        logs = {name: np.zeros((n, tab.n)) for name in ("q", "qd", "u", "Q")}
        thrust, nb, w = np.zeros((n, tab.n_rotors)), np.zeros((n, k), np.int64), np.zeros((n, k))
        sat, ct, x_end = np.zeros(n, np.uint8), np.zeros(n), np.zeros(2 * tab.n)
        failed = ffi.new("int *")
        state = design.new_states(1)
        p = design.ptr
        m = lib.ag_simulate(design.struct, state, c, p(a["q0"]), p(a["qd0"]), p(a["q_des"]), p(a["qd_des"]),
                            p(a["qdd_des"]), p(a["pay_true"]), p(a["pay_decl"]), p(dist), p(a["noise_q"]),
                            p(a["noise_qd"]), p(logs["q"]), p(logs["qd"]), p(logs["u"]), p(logs["Q"]), p(thrust),
                            p(nb, "long long"), p(w), p(sat, "unsigned char"), p(ct), p(x_end), failed)  # fmt: skip
        if failed[0]:
            i = m - 1
            err = np.abs(x_end[: tab.n] - inp.q_des[b, i + 1])
            return divergence(i, inp.dt_c, logs["q"][i], logs["qd"][i], err)
        return SimulationResult(
            t=inp.t, q=logs["q"], qd=logs["qd"], q_des=inp.q_des[b, :n], qd_des=inp.qd_des[b, :n], u=logs["u"],
            Q=logs["Q"], disturbance=inp.dist, payload=inp.pay_true[b], payload_declared=inp.pay_decl[b],
            rotor_thrust=thrust, neighbors=nb, weights=w, saturated=sat.astype(bool), compute_time=ct, engine="compiled",
        )  # fmt: skip

    def tick():
        done[0] += 1
        if progress is not None:
            progress("simulate", done[0], B)

    workers = _threads(B)
    if workers == 1:
        out = []
        for b in range(B):
            out.append(run(b))
            tick()
        return out
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run, b) for b in range(B)]
        for _ in as_completed(futures):
            tick()
        return [f.result() for f in futures]


ENGINES.register("compiled", Engine(supports, simulate_compiled))
