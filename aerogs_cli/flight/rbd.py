"""The C rigid-body algorithms (``c/aerogs_rbd.c``) over :class:`ModelTables`, from Python.

:class:`CModel` holds one model's tables as C arrays and the ``aerogs_model`` struct that
points at them, in the runtime library of one precision; its methods evaluate one state
(the batch is the caller's loop: these are the flight and plant algorithms, not a
vectorised path).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from .build import load_runtime
from .model_tables import ModelTables

__all__ = ["CModel"]


class CModel:
    """One model's tables in C.

    Parameters
    ----------
    tables : ModelTables
    precision : {"double", "float"}
    runtime : Runtime, optional
        The runtime library to use (its precision wins); default: the one of ``precision``.

    Attributes
    ----------
    struct : cffi pointer to ``aerogs_model``
        Valid while this object lives (it keeps the arrays).
    n : int
        Degrees of freedom.

    Raises
    ------
    CompilerError
        The runtime library cannot be built.
    """

    def __init__(self, tables: ModelTables, precision: str = "double", *, runtime=None):
        self.tables = tables
        self.runtime = rt = runtime or load_runtime(precision)
        precision = rt.precision
        self.n = tables.n
        self._dtype = np.float64 if precision == "double" else np.float32
        self._arrays = tables.flat(self._dtype)
        ffi = rt.ffi
        s = ffi.new("aerogs_model *")
        s.n = tables.n
        for name in ("parent", "kind", "q_index", "flags"):
            setattr(s, name, ffi.cast("const int *", ffi.from_buffer(self._arrays[name])))  # self keeps them
        for name in ("axis", "rotation", "translation", "mass", "com", "inertia"):
            setattr(s, name, ffi.cast(f"const {rt.real} *", ffi.from_buffer(self._arrays[name])))
        for k in range(3):
            s.gravity[k] = self._arrays["gravity"][k]
            s.payload_translation[k] = self._arrays["payload_translation"][k]
        for k in range(9):
            s.payload_rotation[k] = self._arrays["payload_rotation"][k]
        s.payload_joint = int(tables.payload_joint)
        self.struct = s

    def _vec(self, x, name: str, width: int | None = None) -> np.ndarray:
        a = np.ascontiguousarray(x, dtype=self._dtype)
        if a.shape != (width or self.n,):
            raise InputError(f"{name} must have shape ({width or self.n},), got {a.shape}")
        return a

    def _ptr(self, a: np.ndarray):
        return self.runtime.ffi.from_buffer(f"{self.runtime.real}[]", a)  # keeps a alive

    def _payload(self, payload):
        return self.runtime.ffi.NULL if payload is None else self._ptr(self._vec(payload, "payload", 4))

    def rnea(self, q, qd, qdd, payload=None) -> np.ndarray:
        """Inverse dynamics ``tau = M qdd + C qd + G``; q, qd, qdd shape (n,), payload (4,)."""
        out = np.zeros(self.n, self._dtype)
        args = [self._ptr(self._vec(x, name)) for x, name in ((q, "q"), (qd, "qd"), (qdd, "qdd"))]
        self.runtime.lib.aerogs_rnea(self.struct, self._payload(payload), *args, self._ptr(out))
        return out

    def bias_forces(self, q, qd, payload=None) -> np.ndarray:
        """``N = C(q, qd) qd + G(q)``, shape (n,), N and N m."""
        out = np.zeros(self.n, self._dtype)
        self.runtime.lib.aerogs_bias(self.struct, self._payload(payload), self._ptr(self._vec(q, "q")),
                                     self._ptr(self._vec(qd, "qd")), self._ptr(out))  # fmt: skip
        return out

    def gravity(self, q, payload=None) -> np.ndarray:
        """Generalised gravity ``G(q)``, shape (n,)."""
        out = np.zeros(self.n, self._dtype)
        self.runtime.lib.aerogs_gravity(self.struct, self._payload(payload), self._ptr(self._vec(q, "q")),
                                        self._ptr(out))  # fmt: skip
        return out

    def mass_matrix(self, q, payload=None) -> np.ndarray:
        """Mass matrix ``M(q)``, shape (n, n), symmetric (both triangles computed)."""
        out = np.zeros((self.n, self.n), self._dtype)
        self.runtime.lib.aerogs_crba(self.struct, self._payload(payload), self._ptr(self._vec(q, "q")),
                                     self._ptr(out))  # fmt: skip
        return out

    def forward_dynamics(self, q, qd, tau, payload=None) -> np.ndarray:
        """Accelerations ``qdd`` with ``M qdd + N = tau`` (articulated-body algorithm), shape (n,)."""
        out = np.zeros(self.n, self._dtype)
        args = [self._ptr(self._vec(x, name)) for x, name in ((q, "q"), (qd, "qd"), (tau, "tau"))]
        self.runtime.lib.aerogs_aba(self.struct, self._payload(payload), *args, self._ptr(out))
        return out
