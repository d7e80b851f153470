"""The controller registry and the ControlLaw protocol: a controller added in a test alone."""

from __future__ import annotations

import numpy as np
import pytest

from aerogs_cli.design.online import Command, ControlLaw
from aerogs_cli.laws.base import ComputedTorque
from aerogs_cli.core.registry import CONTROLLERS
from aerogs_cli.design.folder import load_design
from aerogs_cli.laws.registry import BuiltController, register_controller
from aerogs_cli.core.errors import DivergenceError, InputError
from aerogs_cli.simulation import simulate_batch


class ScaledComputedTorque:
    """Computed torque with its generalised force scaled (a toy law: only ``batch``)."""

    def __init__(self, model, wn: float, scale: float):
        self.inner = ComputedTorque(model, wn)
        self.scale = scale

    def batch(self, q, qd, q_des, qd_des, qdd_des, payload) -> Command:
        c = self.inner.batch(q, qd, q_des, qd_des, qdd_des, payload)
        return Command(self.scale * c.Q, c.clusters, c.weights)


@pytest.fixture
def scaled_ct():
    """Register ``scaled-ct`` for one test (a design is not needed; ``cfg`` gives wn)."""

    @register_controller("scaled-ct", "computed torque, force scaled by 1", needs_design=False, switching=False)
    def _build(design, cfg):
        law = ScaledComputedTorque(cfg.model, cfg.simulate.computed_torque_wn, 1.0)
        return BuiltController("scaled-ct", law, 0, "toy", None if design is None else design.T)

    yield "scaled-ct"
    CONTROLLERS.unregister("scaled-ct")


def _short(cfg, controller="scheduled"):
    sim = cfg.simulate.model_copy(update={"engine": "python", "controller": controller})
    return sim, cfg.scenario.model_copy(update={"duration": 0.5})


def test_a_registered_toy_controller_is_accepted_and_flies(scaled_ct, cert_cfg, pipeline):
    from aerogs_cli.core.config import SimulateConfig

    assert SimulateConfig(controller=scaled_ct, compare=("scheduled", scaled_ct)).controller == scaled_ct
    design = load_design(pipeline)
    bc = design.controller(scaled_ct, cert_cfg)
    assert isinstance(bc.controller, ControlLaw)
    sim, sc = _short(cert_cfg)
    T = cert_cfg.tune.T
    toy, = simulate_batch(cert_cfg.model, bc.controller, [sc], sim, noise_seeds=[0], k=1, T=T)
    ref, = simulate_batch(cert_cfg.model, design.controller("computed-torque", cert_cfg).controller, [sc], sim,
                          noise_seeds=[0], k=1, T=T)  # fmt: skip
    np.testing.assert_array_equal(toy.q, ref.q)  # scale 1: the same law
    assert np.max(np.abs(toy.q - toy.q_des)) < 0.05
    # scale 0: no force at all, the vehicle falls: the scaled force is what flies
    bc.controller.scale = 0.0
    out, = simulate_batch(cert_cfg.model, bc.controller, [sc.model_copy(update={"duration": 3.0})], sim,
                          noise_seeds=[0], k=1, T=T)  # fmt: skip
    assert isinstance(out, DivergenceError)


def test_unknown_or_design_less_controllers_are_refused(cert_cfg, pipeline):
    from aerogs_cli.core.config import SimulateConfig

    with pytest.raises(ValueError, match="unknown controller 'scaled-ct'"):
        SimulateConfig(controller="scaled-ct")
    with pytest.raises(InputError, match="unknown controller 'scaled-ct'"):
        load_design(pipeline).controller("scaled-ct", cert_cfg)
    with pytest.raises(InputError, match="made from a design"):
        CONTROLLERS["scheduled"](None, cert_cfg)  # the registry's entry is the builder Design.controller calls
    assert CONTROLLERS["computed-torque"](None, cert_cfg).name == "computed-torque"  # needs none
    with pytest.raises(ValueError, match="already registered"):
        register_controller("scheduled", "again")(lambda design, cfg: None)


def test_the_simulator_refuses_an_object_without_batch(cert_cfg):
    sim, sc = _short(cert_cfg)

    class OneState:
        def __call__(self, *args):
            return None

    assert not isinstance(OneState(), ControlLaw)
    with pytest.raises(TypeError, match="not a ControlLaw"):
        simulate_batch(cert_cfg.model, OneState(), [sc], sim, noise_seeds=[0], k=1, T=cert_cfg.tune.T)


TOY_PLUGIN = '''
"""A toy controller: computed torque at half the natural frequency (one plugin module)."""
from aerogs_cli.laws.registry import register_controller


@register_controller("toy-ct", "computed torque at half the configured wn", needs_design=False, switching=False)
def _toy(design, cfg):
    from aerogs_cli.laws.base import ComputedTorque
    from aerogs_cli.laws.registry import BuiltController

    wn = cfg.simulate.computed_torque_wn / 2
    return BuiltController("toy-ct", ComputedTorque(cfg.model, wn), 0, f"toy, wn = {wn:g} rad/s", None)
'''


def test_a_controller_is_one_module_of_the_plugin_package(tmp_path, monkeypatch, quick_cfg, pipeline):
    """A module dropped in aerogs_cli/laws registers a controller that the config, the
    library and the simulate command then accept by name, with nothing else touched."""
    import sys

    from aerogs_cli import laws
    from aerogs_cli.core.config import SimulateConfig
    from aerogs_cli.laws import discover_controllers

    from .helpers import invoke

    (tmp_path / "toy_plugin.py").write_text(TOY_PLUGIN)
    monkeypatch.setattr(laws, "__path__", [*laws.__path__, str(tmp_path)])
    try:
        assert discover_controllers() == ["aerogs_cli.laws.toy_plugin"]
        assert discover_controllers() == []  # once
        assert SimulateConfig(controller="toy-ct").controller == "toy-ct"
        bc = load_design(pipeline).controller("toy-ct", quick_cfg)
        assert bc.name == "toy-ct" and isinstance(bc.controller, ControlLaw)
        res = invoke("simulate", "--design", pipeline, "-c", "configs/quick.toml", "--controller", "toy-ct",
                     "--out", tmp_path / "toy")
        assert res.exit_code == 0, res.output
        assert "toy, wn = " in res.stdout
    finally:
        CONTROLLERS.unregister("toy-ct")
        sys.modules.pop("aerogs_cli.laws.toy_plugin", None)
    with pytest.raises(ValueError):
        SimulateConfig(controller="toy-ct")


# --------------------------------------------------------------------------------------
# what a law declares: the engines it runs on, whether it has C tables
# --------------------------------------------------------------------------------------


@pytest.fixture
def plugin_laws():
    """Two plugin laws for one test: ``py-ct`` (computed torque declared for the Python
    engine only, as a plugin is by default) and ``blend-c`` (the scheduled law declared
    with the compiled engine and C tables)."""

    @register_controller("py-ct", "computed torque, declared Python only", needs_design=False, switching=False)
    def _py(design, cfg):
        return BuiltController("py-ct", ComputedTorque(cfg.model, cfg.simulate.computed_torque_wn), 0, "py", None)

    @register_controller("blend-c", "the scheduled law again", engines=("compiled", "python"), c_tables=True)
    def _blend(design, cfg):
        from aerogs_cli.laws.factory import scheduled_law

        return scheduled_law(design, cfg, k=cfg.scheduler.k_neighbors, name="blend-c")

    yield
    CONTROLLERS.unregister("py-ct")
    CONTROLLERS.unregister("blend-c")


def test_simulation_records_the_engine_that_ran(plugin_laws, copy, tmp_path):
    """Before: a plugin law ran on the Python engine (1,156 us/step against 4.65) while
    simulation.h5 said nothing but the config's engine = "compiled"."""
    from aerogs_cli.artifacts import read_artifact

    from .conftest import CERTIFIED
    from .helpers import invoke

    res = invoke("simulate", "-c", CERTIFIED, "--artifacts", copy, "--controller", "py-ct", "--allow-stale")
    assert res.exit_code == 0, res.output
    assert "warning: controller 'py-ct' runs on the python engine (it declares no compiled one)" in res.stderr
    art = read_artifact(copy / "simulation.h5", "simulate")
    assert art.attrs["engine"] == "python"
    assert "us/step (mean, python engine)" in res.stdout
    res = invoke("simulate", "-c", CERTIFIED, "--artifacts", copy, "--allow-stale")
    assert res.exit_code == 0, res.output
    assert "warning" not in res.stderr
    assert read_artifact(copy / "simulation.h5", "simulate").attrs["engine"] == "compiled"


def test_export_takes_every_law_with_c_tables(plugin_laws, copy, tmp_path):
    from aerogs_cli.laws.registry import exportable

    from .conftest import CERTIFIED
    from .helpers import invoke, one_line

    # in registration order (the built-ins as discovered, then the plugin)
    assert set(exportable()) == {"scheduled", "hard-switch", "global", "computed-torque", "blend-c"}
    assert exportable()[-1] == "blend-c"
    res = invoke("export", "-c", CERTIFIED, "--artifacts", copy, "--controller", "blend-c", "--out", tmp_path / "c")
    assert res.exit_code == 0, res.output
    same = invoke("export", "-c", CERTIFIED, "--artifacts", copy, "--out", tmp_path / "s")
    assert same.exit_code == 0, same.output
    assert (tmp_path / "c" / "aerogs.c").read_bytes() == (tmp_path / "s" / "aerogs.c").read_bytes()
    for name in ("py-ct",):
        line = one_line(invoke("export", "-c", CERTIFIED, "--artifacts", copy, "--controller", name, "--out", tmp_path / name))
        assert line == (f"error: --controller: {name!r} cannot be exported (it has no C tables; "
                        f"one of {', '.join(exportable())})")  # fmt: skip
        assert not (tmp_path / name).exists()
    # computed torque has no tables but C code: the model online (here the paper's generated M and N)
    ct = invoke("export", "-c", CERTIFIED, "--artifacts", copy, "--controller", "computed-torque", "--out", tmp_path / "ct")
    assert ct.exit_code == 0, ct.output
    assert "AEROGS_LAW_COMPUTED_TORQUE" in (tmp_path / "ct" / "aerogs.c").read_text()


def test_a_law_declares_python_among_known_engines():
    for engines in (("compiled",), ("python", "gpu")):
        with pytest.raises(ValueError, match="engines must include 'python'"):
            register_controller("bad-engines", "x", engines=engines)
    assert "bad-engines" not in CONTROLLERS
    assert {n: e.engines for n, e in CONTROLLERS.items() if n in ("scheduled", "computed-torque")} == {
        "scheduled": ("compiled", "python"), "computed-torque": ("compiled", "python")}
