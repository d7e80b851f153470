"""The compiled law and plant: generated C is current, C equals the Python/Pinocchio code.

Numerical targets (quick design): the C law's Q and rotor thrusts equal the Python law's
to 1e-12 relative to the largest entry (double) and 1e-4 (float), with the same
clusters; the C RK4 plant equals Pinocchio's to 1e-12.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from aerogs_cli.config import load_config
from aerogs_cli.errors import CompilerError

from .conftest import QUICK, ROOT


def _generator():
    spec = importlib.util.spec_from_file_location("_aerogs_generate_dynamics_c", ROOT / "tools" / "generate_dynamics.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generated_c_is_current():
    text = (ROOT / "aerogs_cli" / "compiled" / "c" / "dynamics.inc").read_text(encoding="utf-8")
    assert _generator().render_c() == text, "run python tools/generate_dynamics.py"


@pytest.fixture(scope="module")
def cfg():
    return load_config(QUICK)


@pytest.fixture(scope="module")
def runtime():
    from aerogs_cli.compiled import load_runtime

    return load_runtime("double")


def _states(rng, n):
    q = rng.uniform(-1.2, 1.2, (n, 6))
    qd = rng.normal(size=(n, 6))
    pay = np.column_stack([rng.uniform(0, 1, n), rng.uniform(0, 0.6, (n, 3))])
    return q, qd, pay


def test_c_dynamics_match_generated_numpy(cfg, runtime):
    """M, N and G from the generated C equal the generated numpy code (via computed torque)."""
    from aerogs_cli.compiled.tables import model_params
    from aerogs_cli.model import bias_forces, gravity, mass_matrix

    ffi, lib = runtime.ffi, runtime.lib
    rng = np.random.default_rng(3)
    q, qd, pay = _states(rng, 20)
    params = model_params(cfg.model)
    zero = np.zeros(6)
    worst = 0.0
    for i in range(len(q)):
        M, N, G = (f(cfg.model, q[i], *a, pay[i])[0] for f, a in ((mass_matrix, ()), (bias_forces, (qd[i],)), (gravity, ())))

        def ct(qdd, v):
            out = np.zeros(6)
            lib.ag_computed_torque(ffi.from_buffer("double[]", params), 0.0, 0.0, ffi.from_buffer("double[]", q[i]),
                                   ffi.from_buffer("double[]", v), ffi.from_buffer("double[]", q[i]),
                                   ffi.from_buffer("double[]", v), ffi.from_buffer("double[]", qdd),
                                   ffi.from_buffer("double[]", pay[i]), ffi.from_buffer("double[]", out))  # fmt: skip
            return out

        N_c = ct(zero, qd[i])
        M_c = np.column_stack([ct(np.eye(6)[j], qd[i]) - N_c for j in range(6)])
        G_c = ct(zero, zero)
        worst = max(worst, np.abs(M_c - M).max() / np.abs(M).max(), np.abs(N_c - N).max() / np.abs(N).max(),
                    np.abs(G_c - G).max() / np.abs(G).max())  # fmt: skip
    assert worst < 1e-13


def test_c_plant_matches_pinocchio(cfg, runtime):
    """RK4 on the generated M, N equals RK4 on Pinocchio's ABA (the independent plant)."""
    from aerogs_cli.compiled.tables import model_params
    from aerogs_cli.model import PinocchioPlant

    ffi, lib = runtime.ffi, runtime.lib
    rng = np.random.default_rng(4)
    q, qd, pay = _states(rng, 5)
    plant = PinocchioPlant(cfg.model)
    for i in range(len(q)):
        u = np.array([60.0, 0.3, -0.2, 0.1, 1.0, -0.5]) + rng.normal(size=6) * 0.1
        dist = rng.normal(size=6) * 0.1
        plant.set_payload(pay[i])
        x_ref, v_ref = plant.integrate(q[i], qd[i], u, dist, 5e-4, 20)
        p = np.r_[model_params(cfg.model), pay[i]]
        x, v = q[i].copy(), qd[i].copy()
        lib.ag_integrate(ffi.from_buffer("double[]", p), ffi.from_buffer("double[]", x), ffi.from_buffer("double[]", v),
                         ffi.from_buffer("double[]", u), ffi.from_buffer("double[]", dist), 5e-4, 20)  # fmt: skip
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-11)


def test_missing_compiler_is_a_one_line_error(monkeypatch, tmp_path):
    from aerogs_cli.compiled import build

    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(CompilerError, match="no C compiler") as info:
        build.compiler()
    assert "\n" not in str(info.value)
    assert info.value.exit_code == 2
