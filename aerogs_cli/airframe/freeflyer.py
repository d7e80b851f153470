"""Exact conversion between the project's coordinates and Pinocchio's free-flyer.

Project coordinates (x, y held): ``q = [z, phi, theta, psi, j]``, rates
``qd = [z_dot, phi_dot, theta_dot, psi_dot, j_dot]``.  With the horizontal position
free the full coordinates are ``[x, y, z, phi, theta, psi, j]``.

Pinocchio's free-flyer configuration is ``[p (3), quaternion (x, y, z, w), j]`` with
``p`` the base origin in the world; its velocity ``v = [v_lin, omega, j_dot]`` is the
base origin's linear velocity and the angular velocity, both in the *local* (base)
frame.  With ``R = Rz(psi) Ry(theta) Rx(phi)`` and ``W`` of
:func:`~aerogs_cli.airframe.base.euler_rate_matrix`,

    v = S(q) qd,     S = [[R^T, 0, 0], [0, W, 0], [0, 0, I]]    (full coordinates),

and its time derivative along the motion, used for ``v_dot = S q_ddot + S_dot qd``:

    S_dot qd = [-omega x (R^T p_dot),  W_dot [phi_dot, theta_dot, psi_dot],  0],
    W_dot = dW/dphi phi_dot + dW/dtheta theta_dot,  omega = W [phi_dot, theta_dot, psi_dot].

Holding x and y drops the first two columns of S (their generalised forces are the
constraint forces that hold the position).  A joint with ``nq = 2`` in Pinocchio
(continuous) is stored as ``(cos a, sin a)``.
"""

from __future__ import annotations

import numpy as np

from .base import euler_rate_matrix

__all__ = ["rotation", "euler_from_rotation", "to_pinocchio", "from_pinocchio", "velocity_map", "velocity_map_dot",
           "batch_maps"]


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """``R = Rz(psi) Ry(theta) Rx(phi)``, (3, 3)."""
    cf, sf, ct, st, cs, ss = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return np.array([
        [cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf],
        [ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf],
        [-st, ct * sf, ct * cf],
    ])  # fmt: skip


def euler_from_rotation(R: np.ndarray) -> np.ndarray:
    """ZYX angles ``[phi, theta, psi]`` of R, theta in (-pi/2, pi/2)."""
    theta = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    return np.array([np.arctan2(R[2, 1], R[2, 2]), theta, np.arctan2(R[1, 0], R[0, 0])])


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s
    return np.array([x, y, z, w])


def _rot_of_quat(x: np.ndarray) -> np.ndarray:
    qx, qy, qz, qw = x / np.linalg.norm(x)
    return np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ])  # fmt: skip


def to_pinocchio(q, qd, joint_nq, xy=(0.0, 0.0), xy_dot=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Project coordinates -> free-flyer ``(q_p, v_p)``.

    Parameters
    ----------
    q, qd : array_like, shape (n,)
        ``[z, phi, theta, psi, j]`` and rates.
    joint_nq : sequence of int
        Pinocchio's nq of each arm joint (1, or 2 for a continuous joint).
    xy, xy_dot : pairs of float
        Horizontal position and velocity (zero when held).
    """
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    R = rotation(*q[1:4])
    joints = []
    for a, k in zip(q[4:], joint_nq):
        joints.extend([np.cos(a), np.sin(a)] if k == 2 else [a])
    qp = np.concatenate([[xy[0], xy[1], q[0]], _quat(R), joints])
    p_dot = np.array([xy_dot[0], xy_dot[1], qd[0]])
    omega = euler_rate_matrix(q[1], q[2])[0] @ qd[1:4]
    vp = np.concatenate([R.T @ p_dot, omega, qd[4:]])
    return qp, vp


def from_pinocchio(qp, vp, joint_nq) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Free-flyer ``(q_p, v_p)`` -> ``(q, qd, xy, xy_dot)`` (the inverse of :func:`to_pinocchio`)."""
    qp = np.asarray(qp, float)
    vp = np.asarray(vp, float)
    R = _rot_of_quat(qp[3:7])
    ang = euler_from_rotation(R)
    joints, i = [], 7
    for k in joint_nq:
        joints.append(np.arctan2(qp[i + 1], qp[i]) if k == 2 else qp[i])
        i += k
    p_dot = R @ vp[:3]
    rates = np.linalg.solve(euler_rate_matrix(ang[0], ang[1])[0], vp[3:6])
    q = np.concatenate([[qp[2]], ang, joints])
    qd = np.concatenate([[p_dot[2]], rates, vp[6:]])
    return q, qd, qp[:2].copy(), p_dot[:2].copy()


def velocity_map(q, held: bool = True) -> np.ndarray:
    """S(q): ``v_p = S qd``; shape (6 + m, 4 + m) held, (6 + m, 6 + m) with x, y free.

    ``q`` is ``[z, phi, theta, psi, j]`` (x and y do not enter S).
    """
    q = np.asarray(q, float)
    m = len(q) - 4
    R = rotation(*q[1:4])
    W = euler_rate_matrix(q[1], q[2])[0]
    S = np.zeros((6 + m, 6 + m))
    S[:3, :3] = R.T
    S[3:6, 3:6] = W
    S[6:, 6:] = np.eye(m)
    return S[:, 2:] if held else S


def velocity_map_dot(q, qd, xy_dot=(0.0, 0.0)) -> np.ndarray:
    """``S_dot(q, qd) qd``, shape (6 + m,): the velocity-product part of ``v_p_dot``."""
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    phi, theta = q[1], q[2]
    dphi, dth = qd[1], qd[2]
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    W = euler_rate_matrix(phi, theta)[0]
    dW_dphi = np.array([[0, 0, 0], [0, -sp, cp * ct], [0, -cp, -sp * ct]])
    dW_dth = np.array([[0, 0, -ct], [0, 0, -sp * st], [0, 0, -cp * st]])
    rates = qd[1:4]
    omega = W @ rates
    R = rotation(*q[1:4])
    p_dot = np.array([xy_dot[0], xy_dot[1], qd[0]])
    out = np.zeros(2 + len(q))
    out[:3] = -np.cross(omega, R.T @ p_dot)
    out[3:6] = (dW_dphi * dphi + dW_dth * dth) @ rates
    return out


def _rotations(q: np.ndarray) -> np.ndarray:
    """R of each row of q (k, n) -> (k, 3, 3)."""
    cf, sf, ct, st = np.cos(q[:, 1]), np.sin(q[:, 1]), np.cos(q[:, 2]), np.sin(q[:, 2])
    cs, ss = np.cos(q[:, 3]), np.sin(q[:, 3])
    R = np.empty((len(q), 3, 3))
    R[:, 0] = np.stack([cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf], axis=1)
    R[:, 1] = np.stack([ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf], axis=1)
    R[:, 2] = np.stack([-st, ct * sf, ct * cf], axis=1)
    return R


def _quats(phi, theta, psi) -> np.ndarray:
    """Quaternions (x, y, z, w) of ZYX angles, (k, 4) (the product of three axis rotations)."""
    cf, sf = np.cos(phi / 2), np.sin(phi / 2)
    ct, st = np.cos(theta / 2), np.sin(theta / 2)
    cs, ss = np.cos(psi / 2), np.sin(psi / 2)
    return np.stack([
        sf * ct * cs - cf * st * ss,
        cf * st * cs + sf * ct * ss,
        cf * ct * ss - sf * st * cs,
        cf * ct * cs + sf * st * ss,
    ], axis=1)  # fmt: skip


def batch_maps(q, qd, joint_nq) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised :func:`to_pinocchio`, :func:`velocity_map` and :func:`velocity_map_dot` (x, y held).

    Parameters
    ----------
    q, qd : ndarray, shape (k, n)
    joint_nq : sequence of int

    Returns
    -------
    qp : (k, nq) ; vp : (k, 6 + m) ; S : (k, 6 + m, n) ; Sd_qd : (k, 6 + m)
    """
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    k, n = q.shape
    m = n - 4
    R = _rotations(q)
    ez = R[:, 2, :]  # R^T e_z (the third row of R)
    phi, theta = q[:, 1], q[:, 2]
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    S = np.zeros((k, 6 + m, n))
    S[:, :3, 0] = ez
    S[:, 3, 1] = 1.0
    S[:, 3, 3] = -st
    S[:, 4, 2] = cp
    S[:, 4, 3] = sp * ct
    S[:, 5, 2] = -sp
    S[:, 5, 3] = cp * ct
    idx = np.arange(m)
    S[:, 6 + idx, 4 + idx] = 1.0
    vp = np.einsum("kij,kj->ki", S, qd)
    omega = vp[:, 3:6]
    dphi, dth, dpsi = qd[:, 1], qd[:, 2], qd[:, 3]
    Sd = np.zeros((k, 6 + m))
    Sd[:, :3] = -np.cross(omega, ez * qd[:, :1])
    Sd[:, 3] = -ct * dth * dpsi
    Sd[:, 4] = -sp * dphi * dth + (cp * ct * dphi - sp * st * dth) * dpsi
    Sd[:, 5] = -cp * dphi * dth + (-sp * ct * dphi - cp * st * dth) * dpsi
    cols = [np.zeros((k, 2)), q[:, :1], _quats(q[:, 1], q[:, 2], q[:, 3])]
    for j, nqj in enumerate(joint_nq):
        a = q[:, 4 + j : 5 + j]
        cols.append(np.hstack([np.cos(a), np.sin(a)]) if nqj == 2 else a)
    return np.hstack(cols), vp, S, Sd
