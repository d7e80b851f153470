"""Rotor tables and thrust allocation for any number of coplanar rotors.

A rotor ``i`` sits at ``p_i`` (m, base frame), pushes along the unit axis ``a_i`` with
thrust ``T_i`` (N) and, spinning, reacts on the body with the torque ``-s_i k_i T_i a_i``
(``s_i = +1`` for a propeller turning counter-clockwise seen from above its thrust
axis, ``-1`` clockwise; ``k_i`` the torque-to-thrust ratio, m).  The wrench about the
base-frame origin is then

    [T_sum, tau_x, tau_y, tau_z] = A [T_1 .. T_r],
    A[:, i] = [a_i . e_z, (p_i x a_i - s_i k_i a_i)_x, (...)_y, (...)_z].

The held-horizontal model (the coordinates ``q = [z, phi, theta, psi, joints]``) has
no use for a force across the body z axis, so every axis must be ``+e_z``: a tilted
rotor is refused naming the rotor (:class:`~aerogs_cli.errors.InputError`), never
silently projected.

Allocation rule (stated, one rule for every layout)
--------------------------------------------------
1. minimum norm: ``T = A^+ w`` (Moore-Penrose pseudo-inverse; exact when r = 4);
2. saturation: each ``T_i`` clipped to ``[thrust_min_i, thrust_max_i]``;
3. the wrench really applied is ``A T_clipped``.
``A`` must have rank 4 (collective thrust, roll, pitch and yaw all reachable), else the
table is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError

__all__ = ["RotorTable", "x_layout", "plus_layout"]

_TILT_TOL = 1e-9


@dataclass(frozen=True)
class RotorTable:
    """Constants of ``r`` rotors (a Model of constants; nothing here changes).

    Attributes
    ----------
    names : tuple of str, length r
    position : ndarray, shape (r, 3)
        Rotor centres in the base frame, m.
    axis : ndarray, shape (r, 3)
        Unit thrust axes in the base frame.
    spin : ndarray, shape (r,)
        +1 counter-clockwise, -1 clockwise (seen from above the thrust axis).
    k : ndarray, shape (r,)
        Torque-to-thrust ratio, m (reaction torque ``-spin k T`` about the axis).
    thrust_min, thrust_max : ndarray, shape (r,)
        Thrust limits, N.
    """

    names: tuple
    position: np.ndarray
    axis: np.ndarray
    spin: np.ndarray
    k: np.ndarray
    thrust_min: np.ndarray
    thrust_max: np.ndarray
    _A: np.ndarray = field(init=False, repr=False, compare=False)
    _A_pinv: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        r = len(self.names)
        if r == 0:
            raise InputError("the airframe declares no rotors")
        arrays = {}
        for name, width in (("position", 3), ("axis", 3), ("spin", None), ("k", None),
                            ("thrust_min", None), ("thrust_max", None)):  # fmt: skip
            a = np.array(getattr(self, name), dtype=float)
            want = (r, width) if width else (r,)
            if a.shape != want or not np.all(np.isfinite(a)):
                raise InputError(f"rotor {name} must be finite with shape {want}, got {a.shape}")
            a.setflags(write=False)
            arrays[name] = a
            object.__setattr__(self, name, a)
        for i, n in enumerate(self.names):
            ax = arrays["axis"][i]
            norm = np.linalg.norm(ax)
            if norm == 0.0:
                raise InputError(f"rotor {n!r}: zero thrust axis")
            if np.linalg.norm(ax / norm - np.array([0.0, 0.0, 1.0])) > _TILT_TOL:
                raise InputError(
                    f"rotor {n!r} is tilted (axis {np.array2string(ax / norm, precision=3)} in the base frame): "
                    "the held-horizontal model cannot use lateral thrust; only rotors along +z are supported"
                )
            if arrays["spin"][i] not in (-1.0, 1.0):
                raise InputError(f"rotor {n!r}: spin must be +1 (ccw) or -1 (cw)")
            if arrays["k"][i] < 0:
                raise InputError(f"rotor {n!r}: torque-to-thrust ratio must be non-negative")
            if not (0.0 <= arrays["thrust_min"][i] < arrays["thrust_max"][i]):
                raise InputError(f"rotor {n!r}: thrust limits must satisfy 0 <= thrust_min < thrust_max")
        A = self._build()
        if np.linalg.matrix_rank(A, tol=1e-9 * max(1.0, np.abs(A).max())) < 4:
            raise InputError(
                f"rotor layout is rank-deficient (rank {np.linalg.matrix_rank(A)} < 4): "
                "collective thrust, roll, pitch and yaw torque are not all reachable"
            )
        P = np.linalg.pinv(A)
        A.setflags(write=False)
        P.setflags(write=False)
        object.__setattr__(self, "_A", A)
        object.__setattr__(self, "_A_pinv", P)

    def _build(self) -> np.ndarray:
        a = self.axis / np.linalg.norm(self.axis, axis=1, keepdims=True)
        torque = np.cross(self.position, a) - (self.spin * self.k)[:, None] * a
        return np.vstack([a[:, 2], torque.T])

    @property
    def count(self) -> int:
        """Number of rotors r."""
        return len(self.names)

    def allocation_matrix(self) -> np.ndarray:
        """A, shape (4, r): rotor thrusts (N) -> [T_sum (N), tau_x, tau_y, tau_z (N m)]."""
        return self._A

    def allocation_pinv(self) -> np.ndarray:
        """A^+, shape (r, 4): the minimum-norm allocation."""
        return self._A_pinv

    def rank(self) -> int:
        """Rank of A (4 for an accepted table)."""
        return int(np.linalg.matrix_rank(self._A))

    def allocate(self, wrench) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Minimum-norm thrusts, then saturation.

        Parameters
        ----------
        wrench : array_like, shape (k, 4)
            Requested ``[T_sum, tau_x, tau_y, tau_z]``, N and N m.

        Returns
        -------
        thrusts : ndarray, shape (k, r)
            Clipped thrusts, N.
        applied : ndarray, shape (k, 4)
            ``A thrusts``, N and N m (equal to the request when nothing saturates).
        flags : ndarray of bool, shape (k, r)
            Rotor i's unclipped thrust is outside its limits.
        """
        w = np.asarray(wrench, float)
        raw = w @ self._A_pinv.T
        flags = (raw < self.thrust_min) | (raw > self.thrust_max)
        thrusts = np.clip(raw, self.thrust_min, self.thrust_max)
        return thrusts, thrusts @ self._A.T, flags


def _layout(n: int, radius: float, offset: float, k: float, thrust_max: float, thrust_min: float) -> RotorTable:
    ang = offset + 2.0 * np.pi * np.arange(n) / n
    pos = np.column_stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(n)])
    spin = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    return RotorTable(
        names=tuple(f"rotor{i + 1}" for i in range(n)), position=pos, axis=np.tile([0.0, 0.0, 1.0], (n, 1)),
        spin=spin, k=np.full(n, k), thrust_min=np.full(n, thrust_min), thrust_max=np.full(n, thrust_max),
    )  # fmt: skip


def x_layout(n: int, radius: float, k: float, thrust_max: float, thrust_min: float = 0.0) -> RotorTable:
    """``n`` rotors evenly spaced on a circle, half a spacing off the x axis, spins alternating."""
    return _layout(n, radius, np.pi / n, k, thrust_max, thrust_min)


def plus_layout(n: int, radius: float, k: float, thrust_max: float, thrust_min: float = 0.0) -> RotorTable:
    """``n`` rotors evenly spaced on a circle, the first on the x axis, spins alternating."""
    return _layout(n, radius, 0.0, k, thrust_max, thrust_min)
