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
    """Raw schedule vectors (n, 12) -> the ``dynamics`` key (n, 12).

    ``[eps1, eps2, 0 x 6, sqrt(m_p), sqrt(I_xx), sqrt(I_yy), sqrt(I_zz)]``, with the
    payload's central inertias about link 2's axes (kg m^2) and velocities zeroed.
    """
    s = np.atleast_2d(np.asarray(schedule, float))
    m, a, b, c = s[:, 8], s[:, 9], s[:, 10], s[:, 11]
    key = np.zeros_like(s)
    key[:, 0:2] = s[:, 0:2]
    key[:, 8] = np.sqrt(np.maximum(m, 0.0))
    key[:, 9] = np.sqrt(np.maximum(m * (b * b + c * c) / 12.0, 0.0))
    key[:, 10] = np.sqrt(np.maximum(m * (a * a + c * c) / 12.0, 0.0))
    key[:, 11] = np.sqrt(np.maximum(m * (a * a + b * b) / 12.0, 0.0))
    return key


class _Dynamics(LookupKind):
    def key(self, schedule: np.ndarray) -> np.ndarray:
        return dynamics_key(schedule)


DYNAMICS = register(_Dynamics("dynamics", "samples", (0, 1, None, None, None, None, None, None, 15, 16, 17, 18),
                              own_range=True, doc="nearest training samples vote in the dynamics key (default)"))  # fmt: skip
