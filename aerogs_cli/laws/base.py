"""The laws: the scheduled law and the comparisons.

Every controller maps the measured state, the reference and the declared payload to a
generalised force ``Q`` (6,) (:class:`~aerogs_cli.design.online.ControlLaw`);
:class:`~aerogs_cli.airframe.actuation.Actuation` turns ``Q`` into physical inputs
``u = B(q)^-1 Q``, rotor thrusts and, optionally, saturated inputs.

``ScheduledController`` (paper eqs. 16, 19-21)
    ``Q = sum_i w_i [M_hat_i qdd_des + Kd'_i e_dot + Kp'_i e + N_hat_i] (+ G(q, payload))``
    over the ``k`` clusters of the lookup, the weight of the others capped at the nearest
    cluster's certified ``blend_cap`` (:mod:`aerogs_cli.robust.blend`).  With ``k = 1`` it
    is the hard-switching law;
    with a one-cluster design, the global model.
``ComputedTorque``
    ``Q = M(q) (qdd_des + Kd e_dot + Kp e) + N(q, q_dot)`` with the exact model and the
    declared payload, uniform critically damped gains: the costly online computation
    that scheduling avoids.

Both laws evaluate their online model terms (G for the scheduled law; M and N for
computed torque) with the same compiled rigid-body engine (Pinocchio, one model per
declared payload), so their measured compute times compare like with like.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.config import ModelConfig
from ..design.constants import ControllerDesign
from ..design.online import Command
from ..design.sampling import schedule_vector
from ..design.scheduler import ScheduleLookup

if TYPE_CHECKING:
    from ..airframe import Airframe

__all__ = ["ScheduledController", "ComputedTorque"]


class _OnlineModel:
    """Exact model terms for a declared payload: one Pinocchio plant of the airframe per distinct payload."""

    def __init__(self, model: "Airframe | ModelConfig"):
        from ..airframe import as_airframe

        self.airframe = as_airframe(model)
        self._engines: dict[tuple, object] = {}

    def engine(self, payload: np.ndarray):
        key = tuple(float(x) for x in payload)
        eng = self._engines.get(key)
        if eng is None:
            eng = self.airframe.plant()
            eng.set_payload(payload)
            self._engines[key] = eng
        return eng

    def gravity(self, q: np.ndarray, payload: np.ndarray) -> np.ndarray:
        """G for each row: q (B, 6), payload (B, 4) -> (B, 6), N and N m."""
        return np.stack([self.engine(p).gravity(x) for x, p in zip(q, payload)])

    def mass_and_bias(self, q, qd, payload) -> tuple[np.ndarray, np.ndarray]:
        """M (B, 6, 6) and N (B, 6) for each row."""
        engs = [self.engine(p) for p in payload]
        M = np.stack([e.mass_matrix(x) for e, x in zip(engs, q)])
        N = np.stack([e.bias_forces(x, v) for e, x, v in zip(engs, q, qd)])
        return M, N


class _OneStep:
    """``law(q, qd, q_des, qd_des, qdd_des, payload)`` on one state, through ``batch``."""

    def __call__(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        """One step: q, qd, q_des, qd_des, qdd_des of shape (6,), payload (4,)."""
        args = (q, qd, q_des, qd_des, qdd_des, payload)
        return self.batch(*(np.asarray(a, float)[None] for a in args)).row(0)


class ScheduledController(_OneStep):
    """Gain-scheduled inverse-dynamics PD law over the k nearest clusters.

    Parameters
    ----------
    model : ModelConfig
    design : ControllerDesign
    lookup : ScheduleLookup
        Its ``k`` is the number of blended clusters (1: hard switching).

    Notes
    -----
    ``batch`` works row by row in exact arithmetic order (``einsum``, no BLAS), so a
    scenario's result does not depend on which other scenarios share the batch.
    """

    def __init__(self, model: ModelConfig, design: ControllerDesign, lookup: ScheduleLookup):
        self.model = model
        self.design = design
        self.lookup = lookup
        self.online = _OnlineModel(model)

    def batch(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        """Blended law for B states: arrays (B, 6) and payload (B, 4) -> Q (B, 6)."""
        d = self.design
        nb = self.lookup.query(schedule_vector(q, qd, payload))
        idx = nb.clusters  # (B, k)
        w = d.blend_weights(idx, nb.weights)  # the certified cap on the others' weight
        Mb = np.einsum("bk,bkij->bij", w, d.M_hat[idx])
        Kpb = np.einsum("bk,bkij->bij", w, d.Kp_q[idx])
        Kdb = np.einsum("bk,bkij->bij", w, d.Kd_q[idx])
        Nb = np.einsum("bk,bki->bi", w, d.N_hat[idx])
        Q = (
            np.einsum("bij,bj->bi", Mb, qdd_des)
            + np.einsum("bij,bj->bi", Kdb, qd_des - qd)
            + np.einsum("bij,bj->bi", Kpb, q_des - q)
            + Nb
        )
        if d.gravity_online:
            Q = Q + self.online.gravity(q, payload)
        return Command(Q=Q, clusters=idx, weights=w)


class ComputedTorque(_OneStep):
    """Exact computed-torque law with uniform gains ``Kp = wn^2``, ``Kd = 2 wn``."""

    def __init__(self, model: ModelConfig, wn: float):
        self.model = model
        self.kp = wn * wn
        self.kd = 2.0 * wn
        self.online = _OnlineModel(model)

    def batch(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        M, N = self.online.mass_and_bias(q, qd, payload)
        y = qdd_des + self.kd * (qd_des - qd) + self.kp * (q_des - q)
        B = len(q)
        return Command(Q=np.einsum("bij,bj->bi", M, y) + N, clusters=np.zeros((B, 0), dtype=np.int64), weights=np.zeros((B, 0)))
