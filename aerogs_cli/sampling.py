"""Sampling the configuration space (``sample`` stage, paper section 4.1).

A sample is a schedule vector

    s = [eps1, eps2, z_dot, phi_dot, theta_dot, psi_dot, eps1_dot, eps2_dot, m_p, a, b, c]

and the dynamics at that state: the inertia matrix M, the bias forces N = C q_dot + G,
the gravity vector G and the input matrix B, evaluated at hover attitude
(phi = theta = psi = 0; z does not enter the dynamics).

The grid is the product of a regular joint-angle grid, the payloads (every non-zero mass
with every dimension set, plus the empty gripper once) and a few velocity vectors (zero,
and the rest drawn once, seeded, within the rate limits).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .config import ModelConfig, SampleConfig
from .model import bias_forces, gravity, input_matrix, mass_matrix

__all__ = ["SCHEDULE_NAMES", "SCHEDULE_UNITS", "SampleSet", "payload_grid", "velocity_vectors", "sample"]

SCHEDULE_NAMES = (
    "eps1", "eps2", "z_dot", "phi_dot", "theta_dot", "psi_dot",
    "eps1_dot", "eps2_dot", "m_p", "a", "b", "c",
)  # fmt: skip
SCHEDULE_UNITS = ("rad", "rad", "m/s", "rad/s", "rad/s", "rad/s", "rad/s", "rad/s", "kg", "m", "m", "m")

ProgressFn = Callable[[str, int, int], None]


@dataclass(frozen=True)
class SampleSet:
    """The valid samples and their dynamics.

    Attributes
    ----------
    schedule : ndarray, shape (n, 12)
        Schedule vectors (see module docstring), SI units.
    q, qd : ndarray, shape (n, 6)
        Generalised coordinates and velocities, ``[z, phi, theta, psi, eps1, eps2]``.
    payload : ndarray, shape (n, 4)
        ``[m_p, a, b, c]``, kg and m.
    M : ndarray, shape (n, 6, 6)
        Inertia matrix (kg, kg m, kg m^2 blocks).
    N, G : ndarray, shape (n, 6)
        Bias forces and gravity vector (N and N m).
    B : ndarray, shape (n, 6, 6)
        Input matrix, ``Q = B u``.
    n_invalid : int
        Grid points dropped because M or N was not finite or M not positive definite.
    velocities : ndarray, shape (n_velocities, 6)
        The velocity vectors used (the first is zero).
    """

    schedule: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    payload: np.ndarray
    M: np.ndarray
    N: np.ndarray
    G: np.ndarray
    B: np.ndarray
    n_invalid: int
    velocities: np.ndarray

    @property
    def schedule_low(self) -> np.ndarray:
        return self.schedule.min(axis=0)

    @property
    def schedule_high(self) -> np.ndarray:
        return self.schedule.max(axis=0)


def payload_grid(cfg: SampleConfig) -> np.ndarray:
    """Payloads of the grid, shape (p, 4): the empty gripper once, then mass x dimensions."""
    rows = []
    for m in cfg.masses:
        if m == 0.0:
            rows.append((0.0, 0.0, 0.0, 0.0))
        else:
            rows.extend((m, *dims) for dims in cfg.dimensions)
    return np.asarray(rows, dtype=float)


def velocity_vectors(cfg: SampleConfig) -> np.ndarray:
    """The velocity vectors, shape (n_velocities, 6): zero, then seeded uniform draws."""
    rng = np.random.default_rng(cfg.seed)
    limits = np.array(
        [cfg.max_z_rate] + [cfg.max_attitude_rate] * 3 + [cfg.max_joint_rate] * 2, dtype=float
    )
    vel = np.zeros((cfg.n_velocities, 6))
    vel[1:] = rng.uniform(-1.0, 1.0, size=(cfg.n_velocities - 1, 6)) * limits
    return vel


def _is_valid(M: np.ndarray, N: np.ndarray) -> np.ndarray:
    finite = np.isfinite(M).all(axis=(1, 2)) & np.isfinite(N).all(axis=1)
    ok = finite.copy()
    if finite.any():
        Mf = np.where(finite[:, None, None], M, np.eye(6))
        sym = 0.5 * (Mf + np.swapaxes(Mf, 1, 2))
        ok &= np.linalg.eigvalsh(sym)[:, 0] > 0.0
    return ok


def sample(model: ModelConfig, cfg: SampleConfig, progress: ProgressFn | None = None) -> SampleSet:
    """Evaluate the dynamics over the configuration-space grid.

    Parameters
    ----------
    model : ModelConfig
        Physical constants.
    cfg : SampleConfig
        The grid.
    progress : callable, optional
        ``progress(task, done, total)``, called after each payload's batch.

    Returns
    -------
    SampleSet
        Order: payload-major, then velocity vector, then joint grid (eps1-major).
    """
    angles = np.linspace(cfg.joint_low, cfg.joint_high, cfg.joint_grid)
    e1, e2 = np.meshgrid(angles, angles, indexing="ij")
    joints = np.column_stack([e1.ravel(), e2.ravel()])  # (g, 2)
    payloads = payload_grid(cfg)
    vel = velocity_vectors(cfg)
    n_j, n_v = len(joints), len(vel)

    # one batch per payload: all velocities x all joint points, vectorised
    q_one = np.zeros((n_v * n_j, 6))
    q_one[:, 4:] = np.tile(joints, (n_v, 1))
    qd_one = np.repeat(vel, n_j, axis=0)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("q", "qd", "payload", "M", "N", "G", "B")}
    for i, pay in enumerate(payloads):
        P = np.broadcast_to(pay, (len(q_one), 4))
        parts["q"].append(q_one)
        parts["qd"].append(qd_one)
        parts["payload"].append(np.array(P))
        parts["M"].append(mass_matrix(model, q_one, P))
        parts["N"].append(bias_forces(model, q_one, qd_one, P))
        parts["G"].append(gravity(model, q_one, P))
        parts["B"].append(input_matrix(q_one))
        if progress is not None:
            progress("sample", i + 1, len(payloads))
    full = {k: np.concatenate(v) for k, v in parts.items()}
    ok = _is_valid(full["M"], full["N"])
    full = {k: v[ok] for k, v in full.items()}
    schedule = np.column_stack([full["q"][:, 4:6], full["qd"], full["payload"]])
    return SampleSet(
        schedule=schedule,
        n_invalid=int((~ok).sum()),
        velocities=vel,
        **full,
    )


def random_states(
    cfg: SampleConfig, low: np.ndarray, high: np.ndarray, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fresh states drawn uniformly over the sampled ranges (not on the grid).

    Joint angles and velocities are uniform over the sampled schedule range
    ``[low, high]``.  When the grid has an empty gripper, a state holds none with the
    grid's share of empty payloads (1 in 16 on the paper grid); otherwise the payload
    mass is uniform over ``(0, max]`` (``[min, max]`` without an empty gripper) and each
    dimension uniform between the smallest and largest configured value.

    Returns
    -------
    schedule : ndarray, shape (n, 12)
    q, qd : ndarray, shape (n, 6)
        Hover attitude, ``z = 0``.
    payload : ndarray, shape (n, 4)
    """
    rng = np.random.default_rng(seed)
    u = rng.uniform(size=(n, 12))
    sched = low + u * (high - low)
    dims = np.asarray(cfg.dimensions, float)
    mass = min(cfg.masses) + u[:, 8] * (max(cfg.masses) - min(cfg.masses))
    if 0.0 in cfg.masses:
        share_empty = 1.0 / len(payload_grid(cfg))
        mass[rng.uniform(size=n) < share_empty] = 0.0
    d = dims.min(axis=0) + u[:, 9:12] * (dims.max(axis=0) - dims.min(axis=0))
    d[mass == 0.0] = 0.0
    sched[:, 8] = mass
    sched[:, 9:12] = d
    q = np.zeros((n, 6))
    q[:, 4:6] = sched[:, 0:2]
    qd = sched[:, 2:8].copy()
    return sched, q, qd, sched[:, 8:12].copy()
