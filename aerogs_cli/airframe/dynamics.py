"""Vectorised rigid-body dynamics of the UAV + 2-link arm + payload.

Coordinates ``q = [z, phi, theta, psi, eps1, eps2]`` (m, rad): UAV height, ZYX Euler
angles ``R = Rz(psi) Ry(theta) Rx(phi)``, and the two arm joint angles (about body y,
zero = arm hanging straight down).  The horizontal position of the UAV is fixed.  The
equations of motion are

    M(q) q_ddot + C(q, q_dot) q_dot + G(q) = Q,    N = C q_dot + G,    Q = B(q) u,

with ``u = [T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]`` (N, N m).  M, C, N, G and V
are generated symbolically by ``tools/generate_dynamics.py`` into
:mod:`aerogs_cli.airframe._generated`; this module validates and batches the inputs.

Conventions shared by every function
------------------------------------
* ``q``, ``qd``, ``Q``: shape ``(n, 6)`` or ``(6,)`` (a single state is ``n = 1``).
  Units: q in [m, rad, rad, rad, rad, rad], qd in [m/s, rad/s, ...], Q in
  [N, N m, N m, N m, N m, N m].
* ``payload``: ``[m_p, a, b, c]`` (kg, m, m, m), shape ``(n, 4)`` or ``(4,)``; a solid
  cuboid grasped at its centre at the tip of link 2, ``m_p = 0`` is an empty gripper.
* Batch sizes broadcast: each input has batch size 1 or the common ``n``.
* Outputs always keep the batch axis, e.g. ``(n, 6, 6)`` for a matrix.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.config import ModelConfig
from ..core.errors import InputError
from . import _generated as _gen
from .base import batch as _batch

__all__ = [
    "mass_matrix",
    "coriolis_matrix",
    "gravity",
    "bias_forces",
    "potential_energy",
    "kinetic_energy",
    "input_matrix",
    "input_matrix_inverse",
    "forward_dynamics",
]

NQ = 6


def _common_n(*arrays: np.ndarray) -> int:
    sizes = {a.shape[0] for a in arrays} - {1}
    if len(sizes) > 1:
        raise InputError(f"batch sizes do not broadcast: {[a.shape[0] for a in arrays]}")
    return sizes.pop() if sizes else 1


def _payload(payload) -> np.ndarray:
    p = _batch(payload, 4, "payload")
    if not np.all(np.isfinite(p)):
        raise InputError("payload must be finite")
    if np.any(p < 0):
        raise InputError("payload mass and dimensions must be non-negative")
    return p


def _params(model: ModelConfig, p: np.ndarray) -> tuple:
    """Generated-code parameters, in ``_generated.PARAM_NAMES`` order."""
    if not isinstance(model, ModelConfig):
        raise InputError("model must be an aerogs_cli.core.config.ModelConfig")
    ix, iy, iz = model.inertia_uav
    rx, ry, rz = model.r0
    return (
        model.m_uav, ix, iy, iz, rx, ry, rz,
        model.link1_length, model.link1_mass, model.link2_length, model.link2_mass,
        model.g, p[:, 0], p[:, 1], p[:, 2], p[:, 3],
    )


def _evaluate(fn, n: int, batches, model: ModelConfig, p: np.ndarray) -> np.ndarray:
    """Call a generated function on (k, 6) state batches and a (k, 4) payload batch.

    Batches of size 1 broadcast against ``n``.  A single state (n = 1) is passed as
    scalars, which is several times faster than length-1 arrays; the batch axis is
    added back.
    """
    params = _params(model, p)
    if n == 1:
        args = [float(v) for b in batches for v in b[0]]
        args += [float(x) if np.ndim(x) == 0 else float(x[0]) for x in params]
        return np.asarray(fn(*args))[None]
    args = []
    for b in batches:
        args.extend(np.broadcast_to(c, (n,)) for c in np.ascontiguousarray(b.T))
    return fn(*args, *params)


def mass_matrix(model: ModelConfig, q, payload) -> np.ndarray:
    """Generalised mass matrix M(q).

    Parameters
    ----------
    model : ModelConfig
        Physical constants.
    q : array_like, shape (n, 6) or (6,)
        Coordinates ``[z, phi, theta, psi, eps1, eps2]``, m and rad.
    payload : array_like, shape (n, 4) or (4,)
        ``[m_p, a, b, c]``, kg and m.

    Returns
    -------
    numpy.ndarray, shape (n, 6, 6)
        Symmetric positive definite M; units kg (z row/column), kg m (z-angle
        coupling), kg m^2 (angle-angle).  Independent of z and psi.
    """
    q = _batch(q, NQ, "q")
    p = _payload(payload)
    n = _common_n(q, p)
    return _evaluate(_gen.mass_matrix, n, (q,), model, p)


def coriolis_matrix(model: ModelConfig, q, qd, payload) -> np.ndarray:
    """Coriolis/centrifugal matrix C(q, qd) built from Christoffel symbols.

    ``C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k``, so that
    ``M_dot - 2 C`` is skew-symmetric.

    Parameters
    ----------
    model : ModelConfig
        Physical constants.
    q : array_like, shape (n, 6) or (6,)
        Coordinates, m and rad.
    qd : array_like, shape (n, 6) or (6,)
        Coordinate rates, m/s and rad/s.
    payload : array_like, shape (n, 4) or (4,)
        ``[m_p, a, b, c]``, kg and m.

    Returns
    -------
    numpy.ndarray, shape (n, 6, 6)
        C such that ``C @ qd`` is in N (z) and N m (angles); entries in kg/s, kg m/s,
        kg m^2/s.
    """
    q = _batch(q, NQ, "q")
    qd = _batch(qd, NQ, "qd")
    p = _payload(payload)
    n = _common_n(q, qd, p)
    return _evaluate(_gen.coriolis_matrix, n, (q, qd), model, p)


def gravity(model: ModelConfig, q, payload) -> np.ndarray:
    """Generalised gravity force G(q) = dV/dq.

    Parameters
    ----------
    model : ModelConfig
        Physical constants.
    q : array_like, shape (n, 6) or (6,)
        Coordinates, m and rad.
    payload : array_like, shape (n, 4) or (4,)
        ``[m_p, a, b, c]``, kg and m.

    Returns
    -------
    numpy.ndarray, shape (n, 6)
        N for z (always the total weight), N m for the angles.
    """
    q = _batch(q, NQ, "q")
    p = _payload(payload)
    n = _common_n(q, p)
    return _evaluate(_gen.gravity, n, (q,), model, p)


def bias_forces(model: ModelConfig, q, qd, payload) -> np.ndarray:
    """Bias forces N(q, qd) = C(q, qd) qd + G(q).

    Parameters
    ----------
    model : ModelConfig
        Physical constants.
    q : array_like, shape (n, 6) or (6,)
        Coordinates, m and rad.
    qd : array_like, shape (n, 6) or (6,)
        Coordinate rates, m/s and rad/s.
    payload : array_like, shape (n, 4) or (4,)
        ``[m_p, a, b, c]``, kg and m.

    Returns
    -------
    numpy.ndarray, shape (n, 6)
        N (z) and N m (angles).
    """
    q = _batch(q, NQ, "q")
    qd = _batch(qd, NQ, "qd")
    p = _payload(payload)
    n = _common_n(q, qd, p)
    return _evaluate(_gen.bias_forces, n, (q, qd), model, p)


def potential_energy(model: ModelConfig, q, payload) -> np.ndarray:
    """Gravitational potential energy V(q).

    ``V = g sum_b m_b h_b`` over the UAV, both links and the payload, with ``h_b`` the
    height of body b's centre of mass above the inertial origin (V = 0 when every centre
    of mass is at z = 0).

    Parameters
    ----------
    model : ModelConfig
        Physical constants.
    q : array_like, shape (n, 6) or (6,)
        Coordinates, m and rad.
    payload : array_like, shape (n, 4) or (4,)
        ``[m_p, a, b, c]``, kg and m.

    Returns
    -------
    numpy.ndarray, shape (n,)
        J.
    """
    q = _batch(q, NQ, "q")
    p = _payload(payload)
    n = _common_n(q, p)
    return _evaluate(_gen.potential_energy, n, (q,), model, p)


def kinetic_energy(model: ModelConfig, q, qd, payload) -> np.ndarray:
    """Kinetic energy T = 1/2 qd^T M(q) qd.

    Parameters
    ----------
    model : ModelConfig
        Physical constants.
    q : array_like, shape (n, 6) or (6,)
        Coordinates, m and rad.
    qd : array_like, shape (n, 6) or (6,)
        Coordinate rates, m/s and rad/s.
    payload : array_like, shape (n, 4) or (4,)
        ``[m_p, a, b, c]``, kg and m.

    Returns
    -------
    numpy.ndarray, shape (n,)
        J.
    """
    qd_b = _batch(qd, NQ, "qd")
    M = mass_matrix(model, q, payload)
    n = _common_n(M, qd_b)
    qd_b = np.broadcast_to(qd_b, (n, NQ))
    return 0.5 * np.einsum("ni,nij,nj->n", qd_b, np.broadcast_to(M, (n, NQ, NQ)), qd_b)


def _w_transpose(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """W(Omega)^T, shape (n, 3, 3)."""
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    wt = np.zeros(phi.shape + (3, 3))
    wt[:, 0, 0] = 1.0
    wt[:, 1, 1] = cp
    wt[:, 1, 2] = -sp
    wt[:, 2, 0] = -st
    wt[:, 2, 1] = sp * ct
    wt[:, 2, 2] = cp * ct
    return wt


def generalized_force(q: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``Q = B(q) u`` without forming B (the simulator's inner loop).

    Same map as ``input_matrix(q) @ u`` (a test checks it): scalar arithmetic for one
    state (the simulator's per-scenario plant loop), elementwise arrays for a batch.

    Parameters
    ----------
    q : ndarray, shape (..., 6)
        Coordinates, m and rad.
    u : ndarray, shape (..., 6)
        ``[T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]``, N and N m.

    Returns
    -------
    ndarray, shape (..., 6)
        Generalised force, N and N m.
    """
    q = np.asarray(q, float)
    u = np.asarray(u, float)
    if q.ndim == 1 and u.ndim == 1:
        sp, cp, st, ct = math.sin(q[1]), math.cos(q[1]), math.sin(q[2]), math.cos(q[2])
        T, tx, ty, tz = u[0], u[1], u[2], u[3]
        return np.array([cp * ct * T, tx, cp * ty - sp * tz, -st * tx + sp * ct * ty + cp * ct * tz, u[4], u[5]])
    sp, cp = np.sin(q[..., 1]), np.cos(q[..., 1])
    st, ct = np.sin(q[..., 2]), np.cos(q[..., 2])
    T, tx, ty, tz = u[..., 0], u[..., 1], u[..., 2], u[..., 3]
    return np.stack([
        cp * ct * T,
        tx,
        cp * ty - sp * tz,
        -st * tx + sp * ct * ty + cp * ct * tz,
        u[..., 4],
        u[..., 5],
    ], axis=-1)  # fmt: skip


def inputs_from_force(q: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``u = B(q)^-1 Q`` without forming B: the inverse of :func:`generalized_force`.

    ``T_sum = Q_z / (cos phi cos theta)``, ``tau_B = W(Omega)^-T Q_Omega``,
    ``tau_j = Q_eps`` (a test checks it against :func:`input_matrix_inverse`).  Singular
    at ``cos phi cos theta = 0``, where it returns non-finite values.

    Parameters
    ----------
    q : ndarray, shape (..., 6)
        Coordinates, m and rad.
    Q : ndarray, shape (..., 6)
        Generalised force, N and N m.

    Returns
    -------
    ndarray, shape (..., 6)
        ``[T_sum, tau_x, tau_y, tau_z, tau_j1, tau_j2]``, N and N m.
    """
    q = np.asarray(q, float)
    Q = np.asarray(Q, float)
    one = q.ndim == 1 and Q.ndim == 1
    sin, cos = (math.sin, math.cos) if one else (np.sin, np.cos)
    sp, cp, st, ct = sin(q[..., 1]), cos(q[..., 1]), sin(q[..., 2]), cos(q[..., 2])
    qz, qphi, qth, qpsi = Q[..., 0], Q[..., 1], Q[..., 2], Q[..., 3]
    a = (qpsi + st * qphi) / ct
    parts = [qz / (cp * ct), qphi, cp * qth + sp * a, -sp * qth + cp * a, Q[..., 4], Q[..., 5]]
    return np.array(parts) if one else np.stack(parts, axis=-1)


def input_matrix(q) -> np.ndarray:
    """Input matrix B(q) with Q = B(q) u.

    ``B = blockdiag(cos(phi) cos(theta), W(Omega)^T, I_2)``: collective thrust along
    body z projected on world z, body torques mapped to Euler-angle forces, joint
    torques unchanged.

    Parameters
    ----------
    q : array_like, shape (n, 6) or (6,)
        Coordinates, m and rad (only phi and theta are used).

    Returns
    -------
    numpy.ndarray, shape (n, 6, 6)
        Dimensionless; maps u = [T_sum (N), tau_x, tau_y, tau_z, tau_j1, tau_j2 (N m)]
        to Q = [N, N m, N m, N m, N m, N m].
    """
    q = _batch(q, NQ, "q")
    phi, theta = q[:, 1], q[:, 2]
    B = np.zeros((q.shape[0], NQ, NQ))
    B[:, 0, 0] = np.cos(phi) * np.cos(theta)
    B[:, 1:4, 1:4] = _w_transpose(phi, theta)
    B[:, 4, 4] = 1.0
    B[:, 5, 5] = 1.0
    return B


def input_matrix_inverse(q) -> np.ndarray:
    """Exact inverse of :func:`input_matrix`, u = B(q)^-1 Q.

    ``B^-1 = blockdiag(1 / (cos(phi) cos(theta)), W^-T, I_2)`` with
    ``W^-1 = [[1, s_phi t_theta, c_phi t_theta], [0, c_phi, -s_phi],
    [0, s_phi / c_theta, c_phi / c_theta]]``.

    Parameters
    ----------
    q : array_like, shape (n, 6) or (6,)
        Coordinates, m and rad (only phi and theta are used).

    Returns
    -------
    numpy.ndarray, shape (n, 6, 6)
        Dimensionless.

    Raises
    ------
    InputError
        If ``cos(phi) cos(theta)`` vanishes for some state (|.| < 1e-12): there B is
        singular (thrust has no vertical component / Euler-angle gimbal lock).
    """
    q = _batch(q, NQ, "q")
    phi, theta = q[:, 1], q[:, 2]
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    if np.any(np.abs(cp * ct) < 1e-12) or not np.all(np.isfinite(cp * ct)):
        raise InputError("input matrix is singular where cos(phi) cos(theta) = 0")
    tt = st / ct
    Binv = np.zeros((q.shape[0], NQ, NQ))
    Binv[:, 0, 0] = 1.0 / (cp * ct)
    # W^-T
    Binv[:, 1, 1] = 1.0
    Binv[:, 2, 1] = sp * tt
    Binv[:, 3, 1] = cp * tt
    Binv[:, 2, 2] = cp
    Binv[:, 3, 2] = -sp
    Binv[:, 2, 3] = sp / ct
    Binv[:, 3, 3] = cp / ct
    Binv[:, 4, 4] = 1.0
    Binv[:, 5, 5] = 1.0
    return Binv


def forward_dynamics(model: ModelConfig, q, qd, payload, Q) -> np.ndarray:
    """Accelerations solving ``M(q) q_ddot = Q - N(q, qd)``.

    Parameters
    ----------
    model : ModelConfig
        Physical constants.
    q : array_like, shape (n, 6) or (6,)
        Coordinates, m and rad.
    qd : array_like, shape (n, 6) or (6,)
        Coordinate rates, m/s and rad/s.
    payload : array_like, shape (n, 4) or (4,)
        ``[m_p, a, b, c]``, kg and m.
    Q : array_like, shape (n, 6) or (6,)
        Generalised forces, N (z) and N m (angles); e.g. ``B(q) u``.

    Returns
    -------
    numpy.ndarray, shape (n, 6)
        q_ddot, m/s^2 and rad/s^2.

    Raises
    ------
    InputError
        If M is exactly singular (theta = +-pi/2, where the Euler rates are undefined).
    """
    q = _batch(q, NQ, "q")
    qd = _batch(qd, NQ, "qd")
    Qb = _batch(Q, NQ, "Q")
    p = _payload(payload)
    n = _common_n(q, qd, p, Qb)
    M = _evaluate(_gen.mass_matrix, n, (q,), model, p)
    N = _evaluate(_gen.bias_forces, n, (q, qd), model, p)
    try:
        return np.linalg.solve(M, (Qb - N)[..., None])[..., 0]
    except np.linalg.LinAlgError as exc:  # only at the Euler-angle singularity
        raise InputError("mass matrix is singular (cos(theta) = 0?)") from exc
