"""The one registry type: a taken name is refused, a missing one is named with the known
ones, and a plugin home imports each of its modules once."""

from __future__ import annotations

import sys

import pytest

from aerogs_cli.core.errors import ConfigError, InputError
from aerogs_cli.core.registry import BIAS_MODELS, CONTROLLERS, FORMULATIONS, Registry, discover


def test_a_taken_name_is_refused_and_the_first_item_kept():
    r = Registry("shape")
    disc, square = object(), object()
    assert r.register("disc", disc) is disc
    assert r.register("disc", disc) is disc  # the same item again (a module imported twice): no change
    with pytest.raises(ValueError, match="shape 'disc' is already registered"):
        r.register("disc", square)
    assert r["disc"] is disc and r.names() == ("disc",) and len(r) == 1
    with pytest.raises(ValueError, match="non-empty name"):
        r.register("", square)


def test_lookup_and_check_name_the_known_ones():
    r = Registry("shape")
    r.register("disc", 1)
    r.register("square", 2)
    assert r.lookup("square") == 2 and r.check("disc") == "disc"
    with pytest.raises(ConfigError, match="unknown shape 'cone'; known: disc, square"):
        r.lookup("cone")
    with pytest.raises(InputError, match="unknown shape 'cone'"):
        r.lookup("cone", InputError)
    with pytest.raises(ValueError, match=r"unknown shape 'cone' \(one of disc, square\)"):
        r.check("cone")
    r.unregister("disc")
    r.unregister("disc")  # already gone: no error
    assert list(r) == ["square"]


def test_discover_imports_every_module_once_in_name_order(tmp_path, monkeypatch):
    pkg = tmp_path / "toyplugins"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    order = tmp_path / "order.txt"
    for name in ("zeta", "alpha", "skipped"):
        (pkg / f"{name}.py").write_text(f"open({str(order)!r}, 'a').write({name!r} + ' ')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import toyplugins

    try:
        assert discover("toyplugins", toyplugins.__path__, skip=("skipped",)) == ["toyplugins.alpha", "toyplugins.zeta"]
        assert discover("toyplugins", toyplugins.__path__, skip=("skipped",)) == []
        assert order.read_text() == "alpha zeta "
    finally:
        for m in [m for m in sys.modules if m.startswith("toyplugins")]:
            del sys.modules[m]


def test_the_front_door_fills_every_registry():
    """Importing anything of aerogs_cli imports every plugin home first."""
    assert {"scheduled", "hard-switch", "global", "computed-torque", "scheduled-c"} <= set(CONTROLLERS)
    assert {"normalized", "paper"} <= set(FORMULATIONS)
    assert {"gravity", "constant"} <= set(BIAS_MODELS)


def test_every_registry_of_the_package_is_the_one_type():
    """Controllers, formulations, bias models, lookups, stages, simulation engines and
    execution backends: one Registry type, so one duplicate policy (refuse)."""
    from aerogs_cli.core.registry import LOOKUPS
    from aerogs_cli.execution import BACKENDS
    from aerogs_cli.pipeline import REGISTRY as STAGES
    from aerogs_cli.simulation.simulator import ENGINES

    for reg in (CONTROLLERS, FORMULATIONS, BIAS_MODELS, LOOKUPS, STAGES, ENGINES, BACKENDS):
        assert isinstance(reg, Registry), reg
        name = next(iter(reg), None)
        if name is not None:
            with pytest.raises(ValueError, match="already registered"):
                reg.register(name, object())
            assert reg[name] is not None
    assert {"sample", "elbow", "cluster", "bound", "tune", "validate", "simulate"} <= set(STAGES)
