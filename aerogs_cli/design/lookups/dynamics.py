"""``dynamics`` (default): the samples vote in a key of what moves the dynamics.

The joint angles and the square roots of the payload mass and of its central inertias
``m (b^2 + c^2) / 12``, ``m (a^2 + c^2) / 12``, ``m (a^2 + b^2) / 12`` (the root spreads
light payloads, where the mass-normalised dynamics change fastest).  Velocities are
left out: with box sampling the bounds cover every velocity of the envelope.  Each key
column is scaled to [0, 1] by the training keys' range, then weighted by the configured
weight of its schedule slot (``m_p, a, b, c`` for the mass and the three inertias).
"""

from __future__ import annotations

import numpy as np

from .base import LookupKind, register

__all__ = ["DYNAMICS", "dynamics_key"]


def dynamics_key(schedule: np.ndarray) -> np.ndarray:
    """Raw schedule vectors (k, 2 n) -> the ``dynamics`` key (k, 2 n).

    ``[joints, 0 x n, sqrt(m_p), sqrt(I_xx), sqrt(I_yy), sqrt(I_zz)]`` (for the paper
    ``[eps1, eps2, 0 x 6, ...]``), with the payload's central inertias about the grasp
    frame's axes (kg m^2) and velocities zeroed.
    """
    s = np.atleast_2d(np.asarray(schedule, float))
    w = s.shape[1]
    j = w // 2 - 4
    m, a, b, c = s[:, w - 4], s[:, w - 3], s[:, w - 2], s[:, w - 1]
    key = np.zeros_like(s)
    key[:, 0:j] = s[:, 0:j]
    key[:, w - 4] = np.sqrt(np.maximum(m, 0.0))
    key[:, w - 3] = np.sqrt(np.maximum(m * (b * b + c * c) / 12.0, 0.0))
    key[:, w - 2] = np.sqrt(np.maximum(m * (a * a + c * c) / 12.0, 0.0))
    key[:, w - 1] = np.sqrt(np.maximum(m * (a * a + b * b) / 12.0, 0.0))
    return key


class _Dynamics(LookupKind):
    def key(self, schedule: np.ndarray) -> np.ndarray:
        return dynamics_key(schedule)


DYNAMICS = register(_Dynamics("dynamics", "samples", (0, 1, None, None, None, None, None, None, 15, 16, 17, 18),
                              own_range=True, doc="nearest training samples vote in the dynamics key (default)"))  # fmt: skip
