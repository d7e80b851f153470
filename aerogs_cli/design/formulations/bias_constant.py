"""Bias model ``constant`` (the paper's): the whole of N in the cluster's constant nominal."""

from __future__ import annotations

from .base import BiasModel, register_bias

CONSTANT = register_bias(BiasModel("constant", False, "the whole of N in the cluster's constant nominal (paper)"))
