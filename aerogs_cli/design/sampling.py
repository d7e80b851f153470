"""Sampling the configuration space (``sample`` stage, paper section 4.1) and the envelope.

A sample is a schedule vector

    s = [eps1, eps2, z_dot, phi_dot, theta_dot, psi_dot, eps1_dot, eps2_dot, m_p, a, b, c]

and the dynamics at that state: the inertia matrix M, the bias forces N = C q_dot + G,
the gravity vector G and the input matrix B, evaluated at hover attitude
(phi = theta = psi = 0; z does not enter the dynamics).

The grid is the product of a regular joint-angle grid over the envelope's joint range
and the payloads (every non-zero mass with every dimension set, plus the empty gripper
once).  Velocities:

``box`` (default)
    one sample per configuration, at rest; the velocity part of N is a quadratic form in
    q_dot (:mod:`aerogs_cli.design.velocity_box`), so the bound covers the envelope's whole
    velocity box by construction.  ``N_center`` holds the bias forces at the centre of
    that box's range (``G + sum_i (r_i^2/2) c_ii``), the value clusters are fitted on.
``vectors`` (paper)
    a few velocity vectors per configuration (zero, and the rest drawn once, seeded,
    within the envelope's rates).

:func:`envelope_states` draws fresh states from the envelope's distribution (for
calibration, testing and the Monte Carlo).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..core.config import EnvelopeConfig, ModelConfig, SampleConfig
from ..airframe import bias_forces, gravity, input_matrix, mass_matrix
from .velocity_box import box_centre, velocity_coefficients

__all__ = [
    "SCHEDULE_NAMES",
    "SCHEDULE_UNITS",
    "SampleSet",
    "payload_grid",
    "velocity_vectors",
    "sample",
    "EnvelopeStates",
    "envelope_states",
    "envelope_ranges",
]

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
        Bias forces at the sample's velocity and gravity vector (N and N m).
    N_center : ndarray, shape (n, 6)
        Bias forces at the centre of the velocity box's range (``box``); equal to ``N``
        for ``vectors``.
    B : ndarray, shape (n, 6, 6)
        Input matrix, ``Q = B u``.
    n_invalid : int
        Grid points dropped because M or N was not finite or M not positive definite.
    velocities : ndarray, shape (n_velocities, 6)
        The velocity vectors used (the first is zero; only zero for ``box``).
    """

    schedule: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    payload: np.ndarray
    M: np.ndarray
    N: np.ndarray
    G: np.ndarray
    B: np.ndarray
    N_center: np.ndarray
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


def velocity_vectors(cfg: SampleConfig, envelope: EnvelopeConfig) -> np.ndarray:
    """The velocity vectors, shape (v, 6): zero, then seeded uniform draws in the envelope's box.

    ``box`` sampling has the zero vector only.
    """
    if cfg.velocity == "box":
        return np.zeros((1, 6))
    rng = np.random.default_rng(cfg.seed)
    limits = np.asarray(envelope.rates, dtype=float)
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


def sample(
    model: ModelConfig, envelope: EnvelopeConfig, cfg: SampleConfig, progress: ProgressFn | None = None
) -> SampleSet:
    """Evaluate the dynamics over the configuration-space grid.

    Parameters
    ----------
    model : ModelConfig
        Physical constants.
    envelope : EnvelopeConfig
        Joint range and velocity box.
    cfg : SampleConfig
        The grid.
    progress : callable, optional
        ``progress(task, done, total)``, called after each payload's batch.

    Returns
    -------
    SampleSet
        Order: payload-major, then velocity vector, then joint grid (eps1-major).
    """
    angles = np.linspace(envelope.joint_low, envelope.joint_high, cfg.joint_grid)
    e1, e2 = np.meshgrid(angles, angles, indexing="ij")
    joints = np.column_stack([e1.ravel(), e2.ravel()])  # (g, 2)
    payloads = payload_grid(cfg)
    vel = velocity_vectors(cfg, envelope)
    n_j, n_v = len(joints), len(vel)

    # one batch per payload: all velocities x all joint points, vectorised
    q_one = np.zeros((n_v * n_j, 6))
    q_one[:, 4:] = np.tile(joints, (n_v, 1))
    qd_one = np.repeat(vel, n_j, axis=0)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("q", "qd", "payload", "M", "N", "G", "B", "N_center")}
    for i, pay in enumerate(payloads):
        P = np.array(np.broadcast_to(pay, (len(q_one), 4)))
        parts["q"].append(q_one)
        parts["qd"].append(qd_one)
        parts["payload"].append(P)
        parts["M"].append(mass_matrix(model, q_one, P))
        N = bias_forces(model, q_one, qd_one, P)
        G = gravity(model, q_one, P)
        parts["N"].append(N)
        parts["G"].append(G)
        parts["B"].append(input_matrix(q_one))
        if cfg.velocity == "box":
            parts["N_center"].append(G + box_centre(velocity_coefficients(model, q_one, P), envelope.rates))
        else:
            parts["N_center"].append(N)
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


def envelope_ranges(envelope: EnvelopeConfig) -> tuple[np.ndarray, np.ndarray]:
    """The envelope as ranges of the 12 schedule variables, (12,) and (12,).

    Payload dimensions run from 0 (the empty gripper) to ``dims_high``.
    """
    e = envelope
    r = np.asarray(e.rates, float)
    low = np.r_[e.joint_low, e.joint_low, -r, 0.0, 0.0, 0.0, 0.0]
    high = np.r_[e.joint_high, e.joint_high, r, e.mass_max, np.asarray(e.dims_high, float)]
    return low, high


@dataclass(frozen=True)
class EnvelopeStates:
    """Fresh states drawn over the envelope.

    Attributes
    ----------
    schedule : ndarray, shape (n, 12)
    q, qd : ndarray, shape (n, 6)
        Attitude within the envelope's roll/pitch range, yaw uniform, ``z = 0``.
    payload : ndarray, shape (n, 4)
    """

    schedule: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    payload: np.ndarray

    def __len__(self) -> int:
        return len(self.q)


def envelope_states(envelope: EnvelopeConfig, n: int, seed: int | tuple[int, ...]) -> EnvelopeStates:
    """``n`` states drawn from the envelope's distribution (see :class:`EnvelopeConfig`).

    Every variable is uniform over its range, both signs for the rates; the gripper is
    empty with probability ``empty_fraction``, else the mass is uniform on
    ``(0, mass_max]`` and each dimension uniform on ``[dims_low, dims_high]``.  The draw
    depends only on ``seed`` and ``n`` (one generator, fixed order of draws); a tuple
    seed ``(stage_seed, item)`` keys a batch to its work item.
    """
    rng = np.random.default_rng(list(seed) if isinstance(seed, tuple) else seed)
    e = envelope
    q = np.zeros((n, 6))
    q[:, 1:3] = rng.uniform(-e.attitude, e.attitude, size=(n, 2))
    q[:, 3] = rng.uniform(-np.pi, np.pi, size=n)
    q[:, 4:6] = rng.uniform(e.joint_low, e.joint_high, size=(n, 2))
    qd = rng.uniform(-1.0, 1.0, size=(n, 6)) * np.asarray(e.rates, float)
    mass = e.mass_max * (1.0 - rng.uniform(size=n))  # (0, mass_max]
    lo, hi = np.asarray(e.dims_low, float), np.asarray(e.dims_high, float)
    dims = lo + rng.uniform(size=(n, 3)) * (hi - lo)
    empty = rng.uniform(size=n) < e.empty_fraction
    mass[empty] = 0.0
    dims[empty] = 0.0
    payload = np.column_stack([mass, dims])
    schedule = np.column_stack([q[:, 4:6], qd, payload])
    return EnvelopeStates(schedule=schedule, q=q, qd=qd, payload=payload)
