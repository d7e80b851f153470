"""The formulation registry: a new formulation is one module, picked up everywhere.

The toy formulation here is ``normalized`` with its additive error doubled and its effort
weight tripled, registered in the test only; bounds, the controller design, tuning and
the configuration must pick it up without any other change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from pydantic import ValidationError

from aerogs_cli.design.bounds import gamma_m_only, local_bounds
from aerogs_cli.core.config import BoundConfig
from aerogs_cli.design.constants import ControllerDesign
from aerogs_cli.core.errors import ConfigError
from aerogs_cli.design.formulations import BIAS_MODELS, FORMULATIONS, bias_model, formulation, register
from aerogs_cli.design.formulations.normalized import Normalized
from aerogs_cli.design.tuning import effort_weight, make_problem


@dataclass(frozen=True)
class Toy(Normalized):
    """``normalized`` with ``Delta_a`` doubled and ``W = 3 M_hat``."""

    def additive_scale(self, scale):
        return 2.0 * np.sqrt(scale)

    def effort_weight(self, M_hat):
        return 3.0 * M_hat


TOY = Toy(name="toy", coordinates="x = R q", a_units="sqrt(kg) m/s^2", dm_text="||toy||", da_text="||2 toy||")


@pytest.fixture
def toy():
    register(TOY)
    yield TOY
    FORMULATIONS.unregister("toy")


def _members(n=60, K=3, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 6, 6))
    M = A @ np.swapaxes(A, 1, 2) + 6.0 * np.eye(6)
    N = rng.normal(size=(n, 6))
    labels = np.arange(n) % K
    M_hat = np.stack([M[labels == k].mean(axis=0) for k in range(K)])
    N_hat = np.stack([N[labels == k].mean(axis=0) for k in range(K)])
    return M, N, labels, M_hat, N_hat


def test_builtins_are_registered():
    assert list(FORMULATIONS) == ["normalized", "paper"]
    assert set(BIAS_MODELS) == {"gravity", "constant"}
    assert bias_model("gravity").gravity_online and not bias_model("constant").gravity_online
    with pytest.raises(ConfigError, match="known: normalized, paper"):
        formulation("nope")


def test_config_accepts_exactly_the_registry(toy, monkeypatch):
    assert BoundConfig(formulation="toy").formulation == "toy"
    FORMULATIONS.unregister("toy")
    with pytest.raises(ValidationError, match="'normalized', 'paper', got 'toy'"):
        BoundConfig(formulation="toy")
    with pytest.raises(ValidationError, match="'constant', 'gravity', got 'online'"):
        BoundConfig(bias="online")


def test_bounds_compute_a_registered_formulation(toy):
    M, N, labels, M_hat, N_hat = _members()
    lb = local_bounds(M, N, labels, M_hat, N_hat, percentile=90.0, nominal="centered")
    gm, ga = lb.gamma("toy")
    gm_n, ga_n = lb.gamma("normalized")
    np.testing.assert_array_equal(gm, gm_n)
    np.testing.assert_allclose(ga, 2.0 * ga_n, rtol=1e-14)
    assert set(lb.members.dm) == {"normalized", "paper", "toy"}
    only = gamma_m_only(M, np.linalg.inv(M), labels, M_hat, formulation="toy", percentile=90.0, nominal="centered")
    np.testing.assert_array_equal(only, gm_n)


def test_design_and_tuning_use_a_registered_formulation(toy, quick_cfg):
    _, _, _, M_hat, N_hat = _members()
    Kp = np.tile(np.arange(1.0, 7.0), (3, 1))
    d = ControllerDesign.from_gains(M_hat, N_hat, Kp, 2 * Kp, formulation="toy", gravity_online=True)
    ref = ControllerDesign.from_gains(M_hat, N_hat, Kp, 2 * Kp, formulation="normalized", gravity_online=True)
    np.testing.assert_array_equal(d.Kp_q, ref.Kp_q)
    W = effort_weight(M_hat, "toy")
    np.testing.assert_array_equal(W, 3.0 * M_hat)
    gm, ga = np.full(3, 0.3), np.full(3, 1.0)
    p_toy = make_problem(quick_cfg.tune, gm, ga, W)
    p_ref = make_problem(quick_cfg.tune, gm, ga, effort_weight(M_hat, "normalized"))
    np.testing.assert_allclose(p_toy.effort_ref, 3.0 * p_ref.effort_ref, rtol=1e-12)


def test_register_refuses_a_taken_name(toy):
    assert FORMULATIONS["toy"] is TOY and formulation("toy") is TOY
    assert register(TOY) is TOY  # the same formulation again (a module imported twice) is no change
    other = Toy(name="toy", coordinates="x = q", a_units="m/s^2", dm_text="||other||", da_text="||other||")
    with pytest.raises(ValueError, match="formulation 'toy' is already registered"):
        register(other)
    with pytest.raises(ValueError, match="formulation 'normalized' is already registered"):
        register(Toy(name="normalized", coordinates="", a_units="", dm_text="", da_text=""))
    assert FORMULATIONS["toy"] is TOY and type(FORMULATIONS["normalized"]).__name__ == "Normalized"


TOY_BIAS = '''
"""A toy bias model: like ``constant`` (one module, dropped into the package)."""
from aerogs_cli.design.formulations.base import BiasModel, register_bias

register_bias(BiasModel("toy-bias", False, "toy: the whole of N in the nominal"))
'''


def test_a_bias_model_is_one_module_of_the_package(tmp_path, monkeypatch):
    """A module dropped in aerogs_cli/design/formulations registers a bias model that the
    config and the library then accept by name, with nothing else touched."""
    import sys

    from aerogs_cli.design import formulations

    (tmp_path / "toy_bias.py").write_text(TOY_BIAS)
    monkeypatch.setattr(formulations, "__path__", [*formulations.__path__, str(tmp_path)])
    try:
        assert formulations.discover_plugins() == ["aerogs_cli.design.formulations.toy_bias"]
        assert formulations.discover_plugins() == []  # once
        assert BoundConfig(bias="toy-bias").bias == "toy-bias"
        b = bias_model("toy-bias")
        N, G = np.ones((3, 6)), np.full((3, 6), 0.25)
        np.testing.assert_array_equal(b.member_bias(N, G), N)  # not gravity-online: all of N
        np.testing.assert_array_equal(bias_model("gravity").member_bias(N, G), N - G)
    finally:
        BIAS_MODELS.unregister("toy-bias")
        sys.modules.pop("aerogs_cli.design.formulations.toy_bias", None)
    with pytest.raises(ValidationError):
        BoundConfig(bias="toy-bias")
