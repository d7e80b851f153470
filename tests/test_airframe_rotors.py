"""Rotor tables: allocation round trip for 4, 6 and 8 rotors (X and + layouts), the
minimum-norm rule, saturation, and the refusals (rank-deficient, tilted)."""

from __future__ import annotations

import numpy as np
import pytest

from aerogs_cli.airframe import PaperAirframe, plus_layout, x_layout
from aerogs_cli.airframe.rotors import RotorTable
from aerogs_cli.core.config import ModelConfig
from aerogs_cli.core.errors import InputError


@pytest.mark.parametrize("layout", [x_layout, plus_layout], ids=["x", "plus"])
@pytest.mark.parametrize("n", [4, 6, 8])
def test_allocation_round_trip(n, layout):
    t = layout(n, 0.3, 0.02, thrust_max=1e3)
    assert t.rank() == 4
    A = t.allocation_matrix()
    w = np.random.default_rng(n).normal(0, 1, (50, 4)) * [2, 0.5, 0.5, 0.05] + [30, 0, 0, 0]
    T, applied, flags = t.allocate(w)
    np.testing.assert_allclose(T @ A.T, w, atol=1e-10)  # the wrench is reproduced
    np.testing.assert_allclose(applied, w, atol=1e-10)
    assert not flags.any()
    # minimum norm: T is orthogonal to the null space of A (any other solution is longer)
    null = np.linalg.svd(A)[2][4:]
    assert np.abs(T @ null.T).max() < 1e-10 if len(null) else True
    # hover of a symmetric layout: equal thrusts
    T0 = t.allocation_pinv() @ [20.0, 0, 0, 0]
    np.testing.assert_allclose(T0, 20.0 / n, rtol=1e-12)


def test_saturation_clips_and_flags():
    t = x_layout(6, 0.3, 0.02, thrust_max=5.0)
    T, applied, flags = t.allocate([[40.0, 0.0, 0.0, 0.0]])  # 6.67 N per rotor asked
    assert np.all(T == 5.0) and flags.all()
    assert applied[0, 0] == pytest.approx(30.0)


def test_paper_rotor_table_matches_the_exact_x_inverse():
    af = PaperAirframe(ModelConfig())
    u = np.random.default_rng(0).normal(0, 3, (30, 6)) + [50, 0, 0, 0, 0, 0]
    from aerogs_cli.airframe.allocation import allocation_matrix, allocation_matrix_inverse

    np.testing.assert_allclose(af.rotors.allocation_matrix(), allocation_matrix(ModelConfig()), atol=1e-15)
    np.testing.assert_allclose(af.rotors.allocation_pinv(), allocation_matrix_inverse(ModelConfig()), atol=1e-13)
    np.testing.assert_allclose(af.rotors.allocate(u[:, :4])[0], af.allocate(u)[0], atol=1e-12)


def _table(pos, spin, axis=None, k=0.02):
    n = len(pos)
    return RotorTable(names=tuple(f"r{i}" for i in range(n)), position=np.asarray(pos, float),
                      axis=np.tile([0.0, 0.0, 1.0], (n, 1)) if axis is None else np.asarray(axis, float),
                      spin=np.asarray(spin, float), k=np.full(n, k), thrust_min=np.zeros(n), thrust_max=np.full(n, 10.0))  # fmt: skip


def test_rank_deficient_layout_refused():
    # four rotors on a line: no roll torque
    with pytest.raises(InputError, match="rank-deficient"):
        _table([[x, 0.0, 0.0] for x in (-0.3, -0.1, 0.1, 0.3)], [1, -1, 1, -1])
    # all spinning one way with no drag difference between pairs is still full rank; no torque ratio is not
    with pytest.raises(InputError, match="rank-deficient"):
        _table([[0.2, 0.2, 0], [-0.2, 0.2, 0], [-0.2, -0.2, 0], [0.2, -0.2, 0]], [1, -1, 1, -1], k=0.0)
    with pytest.raises(InputError, match="rank-deficient"):
        _table([[0.2, 0.0, 0], [-0.2, 0.0, 0], [0.0, 0.2, 0]], [1, -1, 1])  # three rotors


def test_tilted_rotor_refused_naming_it():
    axes = [[0, 0, 1], [0, 0, 1], [0, 0.2, 0.98], [0, 0, 1]]
    with pytest.raises(InputError, match="rotor 'r2' is tilted"):
        _table([[0.2, 0.2, 0], [-0.2, 0.2, 0], [-0.2, -0.2, 0], [0.2, -0.2, 0]], [1, -1, 1, -1], axis=axes)
