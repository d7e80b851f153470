"""Bias model ``gravity``: G is computed exactly online; the cluster's nominal covers ``N - G``."""

from __future__ import annotations

from .base import BiasModel, register_bias

GRAVITY = register_bias(BiasModel("gravity", True, "G computed exactly online; the nominal covers N - G"))
