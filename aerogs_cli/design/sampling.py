"""Sampling the configuration space (``sample`` stage, paper section 4.1) and the envelope.

A sample is a schedule vector (:mod:`aerogs_cli.design.schedule`)

    s = [joints (m), q_dot (n), m_p, a, b, c]     (the paper: eps1, eps2, 6 rates, payload)

and the dynamics at that state: the inertia matrix M, the bias forces N = C q_dot + G,
the gravity vector G and the input matrix B, evaluated at hover attitude
(phi = theta = psi = 0; z does not enter the dynamics).

The joint points, for ``m`` arm joints over the envelope's per-joint ranges:

* ``m <= 2``: the product of a regular grid of ``joint_grid`` points per joint;
* ``m >= 3``: a seeded space-filling design of ``joint_points`` points (scrambled Sobol,
  :func:`joint_design`) instead of the ``joint_grid^m`` grid, which grows exponentially.

Each joint point is combined with the payloads (every non-zero mass with every dimension
set, plus the empty gripper once).  Velocities:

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
from ..airframe import as_airframe
from .schedule import Envelope, PAPER_JOINTS, ScheduleLayout, as_envelope, bind_envelope, schedule_vector
from .velocity_box import box_centre, velocity_coefficients

__all__ = [
    "SCHEDULE_NAMES",
    "SCHEDULE_UNITS",
    "SampleSet",
    "payload_grid",
    "velocity_vectors",
    "joint_points",
    "joint_design",
    "sample",
    "EnvelopeStates",
    "envelope_states",
    "envelope_ranges",
]

#: The paper airframe's schedule names and units (any airframe: :class:`ScheduleLayout`).
SCHEDULE_NAMES = ScheduleLayout(PAPER_JOINTS).names
SCHEDULE_UNITS = ScheduleLayout(PAPER_JOINTS).units

ProgressFn = Callable[[str, int, int], None]


@dataclass(frozen=True)
class SampleSet:
    """The valid samples and their dynamics (``k`` samples, ``n = 4 + m`` coordinates).

    Attributes
    ----------
    schedule : ndarray, shape (k, 2 n)
        Schedule vectors (see module docstring), SI units.
    q, qd : ndarray, shape (k, n)
        Generalised coordinates and velocities, ``[z, phi, theta, psi, joints]``.
    payload : ndarray, shape (k, 4)
        ``[m_p, a, b, c]``, kg and m.
    M : ndarray, shape (k, n, n)
        Inertia matrix (kg, kg m, kg m^2 blocks).
    N, G : ndarray, shape (k, n)
        Bias forces at the sample's velocity and gravity vector (N and N m).
    N_center : ndarray, shape (k, n)
        Bias forces at the centre of the velocity box's range (``box``); equal to ``N``
        for ``vectors``.
    B : ndarray, shape (k, n, n)
        Input matrix, ``Q = B u``.
    n_invalid : int
        Grid points dropped because M or N was not finite or M not positive definite.
    velocities : ndarray, shape (n_velocities, n)
        The velocity vectors used (the first is zero; only zero for ``box``).
    layout : ScheduleLayout
        Names and units of the schedule variables.
    envelope : Envelope
        The envelope sampled, bound to the airframe's joints.
    joint_points : ndarray, shape (g, m)
        The joint points (grid or space-filling design).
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
    layout: ScheduleLayout
    envelope: Envelope
    joint_points: np.ndarray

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


def velocity_vectors(cfg: SampleConfig, envelope: EnvelopeConfig | Envelope) -> np.ndarray:
    """The velocity vectors, shape (v, n): zero, then seeded uniform draws in the envelope's box.

    ``box`` sampling has the zero vector only.
    """
    env = as_envelope(envelope)
    n = env.n
    if cfg.velocity == "box":
        return np.zeros((1, n))
    rng = np.random.default_rng(cfg.seed)
    vel = np.zeros((cfg.n_velocities, n))
    vel[1:] = rng.uniform(-1.0, 1.0, size=(cfg.n_velocities - 1, n)) * env.rates
    return vel


def joint_design(m: int, count: int, seed: int) -> np.ndarray:
    """A seeded space-filling design of ``count`` points in the unit cube ``[0, 1]^m``, (count, m).

    Scrambled Sobol points (Owen scrambling, :class:`scipy.stats.qmc.Sobol`) seeded by
    ``seed``: the same points on every run and machine.  For a power-of-two ``count`` the
    first ``2^k`` points are balanced: each half of every axis holds half of them, and
    the projection on any two axes fills each cell of a ``2^a x 2^b`` grid with
    ``a + b <= k - t`` equally (t the net's quality, small in the first dimensions).
    """
    import warnings

    from scipy.stats import qmc  # here: scipy.stats takes a while to import

    engine = qmc.Sobol(d=int(m), scramble=True, rng=np.random.default_rng(int(seed)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "not a power of 2": balance is then approximate
        return engine.random(int(count))


def joint_points(envelope: EnvelopeConfig | Envelope, cfg: SampleConfig) -> np.ndarray:
    """The joint points of the sample, (g, m): a product grid for ``m <= 2`` (first joint
    major), the space-filling design scaled to the per-joint ranges for ``m >= 3``."""
    env = as_envelope(envelope)
    lo, hi = env.joint_low, env.joint_high
    if env.m == 0:
        return np.zeros((1, 0))
    if env.m <= 2:
        axes = [np.linspace(lo[i], hi[i], cfg.joint_grid) for i in range(env.m)]
        grids = np.meshgrid(*axes, indexing="ij")
        return np.column_stack([g.ravel() for g in grids])
    return lo + joint_design(env.m, cfg.joint_points, cfg.seed) * (hi - lo)


def _is_valid(M: np.ndarray, N: np.ndarray) -> np.ndarray:
    finite = np.isfinite(M).all(axis=(1, 2)) & np.isfinite(N).all(axis=1)
    ok = finite.copy()
    if finite.any():
        Mf = np.where(finite[:, None, None], M, np.eye(M.shape[-1]))
        sym = 0.5 * (Mf + np.swapaxes(Mf, 1, 2))
        ok &= np.linalg.eigvalsh(sym)[:, 0] > 0.0
    return ok


def sample(
    model: ModelConfig, envelope: EnvelopeConfig | Envelope, cfg: SampleConfig, progress: ProgressFn | None = None
) -> SampleSet:
    """Evaluate the dynamics over the configuration-space sample.

    Parameters
    ----------
    model : Airframe, Config or ModelConfig
        The vehicle (a ModelConfig is the paper airframe).
    envelope : EnvelopeConfig or Envelope
        Joint ranges and velocity box (bound to the airframe's joints here).
    cfg : SampleConfig
        The grid (or space-filling design) and payloads.
    progress : callable, optional
        ``progress(task, done, total)``, called after each payload's batch.

    Returns
    -------
    SampleSet
        Order: payload-major, then velocity vector, then joint point (first joint major
        on a grid).
    """
    af = as_airframe(model)
    env = bind_envelope(envelope, af)
    n = af.n
    joints = joint_points(env, cfg)  # (g, m)
    payloads = payload_grid(cfg)
    vel = velocity_vectors(cfg, env)
    n_j, n_v = len(joints), len(vel)

    # one batch per payload: all velocities x all joint points, vectorised
    q_one = np.zeros((n_v * n_j, n))
    q_one[:, 4:] = np.tile(joints, (n_v, 1))
    qd_one = np.repeat(vel, n_j, axis=0)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("q", "qd", "payload", "M", "N", "G", "B", "N_center")}
    for i, pay in enumerate(payloads):
        P = np.array(np.broadcast_to(pay, (len(q_one), 4)))
        parts["q"].append(q_one)
        parts["qd"].append(qd_one)
        parts["payload"].append(P)
        M, N, G = af.dynamics(q_one, qd_one, P)
        parts["M"].append(M)
        parts["N"].append(N)
        parts["G"].append(G)
        parts["B"].append(af.input_matrix(q_one))
        if cfg.velocity == "box":
            parts["N_center"].append(G + box_centre(velocity_coefficients(af, q_one, P), env.rates))
        else:
            parts["N_center"].append(N)
        if progress is not None:
            progress("sample", i + 1, len(payloads))
    full = {k: np.concatenate(v) for k, v in parts.items()}
    ok = _is_valid(full["M"], full["N"])
    full = {k: v[ok] for k, v in full.items()}
    schedule = schedule_vector(full["q"], full["qd"], full["payload"])
    return SampleSet(
        schedule=schedule,
        n_invalid=int((~ok).sum()),
        velocities=vel,
        layout=env.layout,
        envelope=env,
        joint_points=joints,
        **full,
    )


def envelope_ranges(envelope: EnvelopeConfig | Envelope) -> tuple[np.ndarray, np.ndarray]:
    """The envelope as ranges of the ``2 n`` schedule variables, (2 n,) and (2 n,).

    Payload dimensions run from 0 (the empty gripper) to ``dims_high``.
    """
    return as_envelope(envelope).ranges()


@dataclass(frozen=True)
class EnvelopeStates:
    """Fresh states drawn over the envelope.

    Attributes
    ----------
    schedule : ndarray, shape (k, 2 n)
    q, qd : ndarray, shape (k, n)
        Attitude within the envelope's roll/pitch range, yaw uniform, ``z = 0``.
    payload : ndarray, shape (k, 4)
    """

    schedule: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    payload: np.ndarray

    def __len__(self) -> int:
        return len(self.q)


def envelope_states(envelope: EnvelopeConfig | Envelope, n: int, seed: int | tuple[int, ...]) -> EnvelopeStates:
    """``n`` states drawn from the envelope's distribution (see :class:`EnvelopeConfig`).

    Every variable is uniform over its range, both signs for the rates; the gripper is
    empty with probability ``empty_fraction``, else the mass is uniform on
    ``(0, mass_max]`` and each dimension uniform on ``[dims_low, dims_high]``.  The draw
    depends only on ``seed`` and ``n`` (one generator, fixed order of draws); a tuple
    seed ``(stage_seed, item)`` keys a batch to its work item.
    """
    rng = np.random.default_rng(list(seed) if isinstance(seed, tuple) else seed)
    e = as_envelope(envelope)
    q = np.zeros((n, e.n))
    q[:, 1:3] = rng.uniform(-e.attitude, e.attitude, size=(n, 2))
    q[:, 3] = rng.uniform(-np.pi, np.pi, size=n)
    q[:, 4:] = rng.uniform(e.joint_low, e.joint_high, size=(n, e.m))
    qd = rng.uniform(-1.0, 1.0, size=(n, e.n)) * e.rates
    mass = e.mass_max * (1.0 - rng.uniform(size=n))  # (0, mass_max]
    lo, hi = np.asarray(e.dims_low, float), np.asarray(e.dims_high, float)
    dims = lo + rng.uniform(size=(n, 3)) * (hi - lo)
    empty = rng.uniform(size=n) < e.empty_fraction
    mass[empty] = 0.0
    dims[empty] = 0.0
    payload = np.column_stack([mass, dims])
    schedule = schedule_vector(q, qd, payload)
    return EnvelopeStates(schedule=schedule, q=q, qd=qd, payload=payload)
