"""The stage contract is enforced, not trusted (issue 10, defect 5).

Before: a stage declared its config sections and inputs, but its builder got the whole
config and the artifacts folder, so nothing stopped it from reading more (simulate's
global controller read ``bound.formulation``, cluster opened ``elbow.h5`` itself) and a
change of what it read left its artifact "fresh"; the order, file names and schema lived
in a separate table, and the test of the graph was a copy of the declarations.

Here: a builder that reads an undeclared config field or input fails, naming the stage
and the field; what the builders of the certified pipeline read is every declaration
(none is broader than the reads); a toy stage defined below is one declaration, and
the pipeline orders, runs, reports and names it; a cycle is refused.
"""

from __future__ import annotations

import json
import pickle

import numpy as np
import pydantic
import pytest
import typer

from aerogs_cli.artifacts import FILENAMES, REQUIRED_DATASETS, STAGES, Dataset, read_artifact
from aerogs_cli.core.config import ScenarioConfig, load_config
from aerogs_cli.pipeline.contract import config_view
from aerogs_cli.core.errors import (ConfigWriteError, InternalError, StageContractError, StageGraphError, UndeclaredOutput,
                               UndeclaredRead)  # fmt: skip
from aerogs_cli.pipeline import REGISTRY, StageOutput, StageSpec, register, registry, run_stage, stage_order, status

from .conftest import CERTIFIED
from .helpers import ENV, variant


@pytest.fixture
def stages():
    """``register`` for stages defined in a test; the registry is as before afterwards."""
    registry()  # the built-in stages first
    before = set(REGISTRY)
    yield register
    for name in set(REGISTRY) - before:
        REGISTRY.unregister(name)


def toy_build(ctx):
    """A toy builder: the number of samples times the joint grid."""
    s = ctx.input("sample")
    n = len(s["q"]) * ctx.cfg.sample.joint_grid
    return StageOutput(datasets={"n": Dataset(np.asarray(n), "1", "samples x joint grid")}, attrs={"grid": n},
                       summary=[("n", str(n))])  # fmt: skip


def toy(name="toy", build=toy_build, **kw) -> StageSpec:
    decl = dict(filename=f"{name}.h5", sections=("sample.joint_grid",), inputs=("sample",), required_datasets=("n",),
                required_attrs=("grid",), description="a toy stage")  # fmt: skip
    return StageSpec(name=name, build=build, **{**decl, **kw})


# --------------------------------------------------------------------------------------
# (a) an undeclared read fails, naming the stage and the field
# --------------------------------------------------------------------------------------


def test_undeclared_config_value_raises_naming_stage_and_field(stages, copy, cert_cfg):
    def build(ctx):
        ctx.input("sample")
        return StageOutput(datasets={"n": Dataset(ctx.cfg.bound.percentile, "1", "")}, attrs={"grid": 0})

    stages(toy(build=build, sections=("sample.joint_grid", "bound.bias")))
    with pytest.raises(UndeclaredRead) as exc:
        run_stage("toy", cert_cfg, copy)
    assert isinstance(exc.value, StageContractError) and isinstance(exc.value, InternalError)
    assert (exc.value.stage, exc.value.field, exc.value.kind) == ("toy", "bound.percentile", "config")
    assert "stage 'toy'" in str(exc.value) and "config value bound.percentile" in str(exc.value)
    assert not (copy / "toy.h5").exists()  # nothing written


def test_undeclared_section_and_input_raise(stages, copy, cert_cfg):
    def reads_tune(ctx):
        return ctx.cfg.tune

    def reads_cluster(ctx):
        return ctx.input("cluster")

    stages(toy("toy_tune", build=reads_tune))
    stages(toy("toy_input", build=reads_cluster))
    with pytest.raises(UndeclaredRead, match=r"stage 'toy_tune' read config section \[tune\]") as exc:
        run_stage("toy_tune", cert_cfg, copy)
    assert exc.value.field == "tune"
    with pytest.raises(UndeclaredRead, match="stage 'toy_input' read the input 'cluster'") as exc:
        run_stage("toy_input", cert_cfg, copy)
    assert (exc.value.stage, exc.value.field, exc.value.kind) == ("toy_input", "cluster", "input")


def test_an_input_the_config_did_not_choose_is_refused(stages, copy, cert_cfg):
    """cluster reads elbow.h5 only with cluster.k = "elbow"; a builder that reads an
    input its config did not choose is refused (it would be recorded but never checked)."""
    assert REGISTRY["cluster"].inputs == ("sample", "elbow")
    assert REGISTRY["cluster"].inputs_for(cert_cfg) == ("sample",)

    def build(ctx):
        ctx.input("elbow")

    stages(toy(build=build, inputs=("sample", "elbow"), choose_inputs=lambda cfg: ("sample",)))
    with pytest.raises(UndeclaredRead, match="read the input 'elbow'"):
        run_stage("toy", cert_cfg, copy)
    # a choice outside the declared inputs is a broken contract too
    stages(toy("toy_choice", choose_inputs=lambda cfg: ("sample", "tune")))
    with pytest.raises(StageContractError, match="chose inputs"):
        REGISTRY["toy_choice"].inputs_for(cert_cfg)


def test_writes_peeks_and_figures_outside_the_declaration_raise(stages, copy, cert_cfg):
    def writes(ctx):
        ctx.cfg.sample = None

    def peeks(ctx):
        ctx.peek("elbow")

    def draws(ctx):
        out = toy_build(ctx)
        out.figures["toy.png"] = lambda p: p.write_bytes(b"")
        return out

    stages(toy("toy_write", build=writes))
    stages(toy("toy_peek", build=peeks))
    stages(toy("toy_figure", build=draws))
    with pytest.raises(ConfigWriteError, match="stage 'toy_write' wrote config section \\[sample\\]"):
        run_stage("toy_write", cert_cfg, copy)
    with pytest.raises(UndeclaredRead, match="peeked at 'elbow'"):
        run_stage("toy_peek", cert_cfg, copy)
    with pytest.raises(UndeclaredOutput, match="toy.png"):
        run_stage("toy_figure", cert_cfg, copy)
    assert not (copy / "toy_figure.h5").exists() and not (copy / "toy.png").exists()


def test_the_view_exposes_declared_values_only(cert_cfg):
    reads: set[str] = set()
    spec = REGISTRY["validate"]
    view = config_view(cert_cfg, "validate", spec.sections, spec.ignore, reads)
    # a wholly declared section is the real frozen model (library functions take it as is)
    assert view.model is cert_cfg.model and view.scheduler is cert_cfg.scheduler
    with pytest.raises(pydantic.ValidationError):
        view.model.m_uav = 1.0
    assert view.execution is cert_cfg.execution  # never declared, always readable
    # a partly declared section shows its declared values only
    assert view.tune.n_grid == cert_cfg.tune.n_grid
    with pytest.raises(UndeclaredRead, match="tune.generations"):
        view.tune.generations
    with pytest.raises(UndeclaredRead, match="simulate.noise_seed"):
        getattr(view.simulate, "noise_seed", None)  # a default does not hide it
    with pytest.raises(UndeclaredRead, match="through .model_dump"):
        view.simulate.model_dump()
    with pytest.raises(ConfigWriteError, match="simulate.plant_rate"):
        view.simulate.plant_rate = 1.0
    # model_copy: the fields the stage sets itself become readable, the others stay hidden
    sim = view.simulate.model_copy(update={"noise_q": 0.5})
    assert sim.noise_q == 0.5 and sim.control_rate == cert_cfg.simulate.control_rate
    with pytest.raises(UndeclaredRead):
        sim.noise_seed
    # to a worker process: still enforced
    back = pickle.loads(pickle.dumps(sim))
    assert back.noise_q == 0.5
    with pytest.raises(UndeclaredRead) as exc:
        back.noise_seed
    assert pickle.loads(pickle.dumps(exc.value)).field == "simulate.noise_seed"
    assert {"model", "scheduler", "tune.n_grid", "simulate.control_rate"} <= reads
    assert not reads & {"execution", "tune.generations", "simulate.noise_q"}


def test_a_bad_declaration_is_refused_at_registration(stages):
    with pytest.raises(StageContractError, match="has no field 'percentil'"):
        stages(toy(sections=("bound.percentil",)))
    with pytest.raises(StageContractError, match="execution"):
        stages(toy(sections=("execution.backend",)))
    with pytest.raises(StageContractError, match="names itself"):
        stages(toy(inputs=("toy",)))
    with pytest.raises(StageContractError, match="which stage 'sample' writes"):
        stages(toy(filename="samples.h5"))
    with pytest.raises(StageContractError, match="already registered"):
        stages(toy("sample"))
    assert "toy" not in REGISTRY


def test_cli_reports_a_broken_contract_as_a_bug(stages, copy):
    """A stage breaking its contract is a bug: exit 3, one line naming stage and field."""
    from typer.testing import CliRunner

    from aerogs_cli.cli import stages as stage_commands

    def build(ctx):
        return ctx.cfg.bound.percentile

    stages(toy(build=build))
    app = typer.Typer()
    stage_commands.register(app)
    res = CliRunner().invoke(app, ["toy", "-c", str(CERTIFIED), "--artifacts", str(copy)], env=ENV)
    assert res.exit_code == 3, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in res.output
    assert "internal error (UndeclaredRead: stage 'toy' read config section [bound]" in lines[0]


# --------------------------------------------------------------------------------------
# (b) no declaration is broader than what the builders read
# --------------------------------------------------------------------------------------

#: Declared values the certified pipeline does not read, and why (each is read otherwise,
#: see the test below): a needless declaration would make needless staleness.
CONDITIONAL = {"validate": {"simulate.disturbance": "read only when disturbance_end > disturbance_start"}}


def test_every_declared_section_and_value_is_read(pipeline):
    """During the certified pipeline run each builder read, through its view, every
    section and value it declares (recorded in the artifact's config_reads_json).

    ``ignore`` fields do not count: they never make a stage stale, so declaring one
    that is not read costs nothing (registration checks that each names a real field).
    """
    for stage in STAGES:
        spec = REGISTRY[stage]
        reads = set(json.loads(read_artifact(pipeline / FILENAMES[stage], stage).attrs["config_reads_json"]))
        assert reads <= set(spec.sections) | set(spec.ignore), stage
        skipped = set(CONDITIONAL.get(stage, ()))
        assert not reads & skipped, (stage, "read after all: drop it from CONDITIONAL")
        assert set(spec.sections) - reads == skipped, (stage, "declared but never read")


def test_the_conditional_read_is_a_read(tmp_path):
    """validate's Monte Carlo reads simulate.disturbance when the window is open."""
    from aerogs_cli.simulation.simulator import batch_inputs

    cfg = load_config(variant(tmp_path / "d.toml", {"simulate.disturbance_end": 0.5,
                                                    "simulate.disturbance": [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]}))  # fmt: skip
    spec, reads = REGISTRY["validate"], set()
    view = config_view(cfg, "validate", spec.sections, spec.ignore, reads)
    sim = view.simulate.model_copy(update=dict(noise_q=0.0, noise_qd=0.0))  # as validation.monte_carlo does
    inp = batch_inputs([ScenarioConfig(duration=1.0)], sim, [0])
    assert inp.dist[0, 0] == 1.0
    assert set(CONDITIONAL["validate"]) <= reads


# --------------------------------------------------------------------------------------
# (c) a new stage is one declaration
# --------------------------------------------------------------------------------------


def test_a_toy_stage_is_ordered_run_reported_and_named(stages, copy, cert_cfg, tmp_path):
    stages(toy())
    order = stage_order()
    assert "toy" in STAGES and list(STAGES) == list(order)
    assert order.index("sample") < order.index("toy")
    assert FILENAMES["toy"] == "toy.h5" and REQUIRED_DATASETS["toy"] == ("n",)
    rows = status(cert_cfg, copy)
    assert [r.stage for r in rows] == list(order)
    assert {r.stage: r.state for r in rows}["toy"] == "missing"
    res = run_stage("toy", cert_cfg, copy)
    art = read_artifact(copy / "toy.h5", "toy")
    assert int(art["n"]) == len(read_artifact(copy / "samples.h5", "sample")["q"]) * cert_cfg.sample.joint_grid
    assert res.config_reads == {"sample.joint_grid"}
    assert [d["stage"] for d in art.inputs] == ["sample"]
    rows = {r.stage: r for r in status(cert_cfg, copy)}
    assert all(r.state == "fresh" for r in rows.values()), rows
    # its declared value makes it stale, with the stages made from samples.h5
    changed = load_config(variant(tmp_path / "g.toml", {"sample.joint_grid": 5}))
    rows = {r.stage: r for r in status(changed, copy)}
    assert rows["toy"].reasons == ("config value sample.joint_grid changed", "input samples.h5 will be remade")
    # and it has a command
    from typer.testing import CliRunner

    from aerogs_cli.cli import stages as stage_commands

    app = typer.Typer()
    stage_commands.register(app)
    out = CliRunner().invoke(app, ["toy", "-c", str(CERTIFIED), "--artifacts", str(copy)], env=ENV)
    assert out.exit_code == 0, out.output
    assert f"wrote {copy / 'toy.h5'}" in out.stdout


TOY_STAGE = '''
"""``toy_module``: a stage dropped into aerogs_cli/stages as one module."""
import numpy as np

from aerogs_cli.artifacts import Dataset
from aerogs_cli.pipeline import StageOutput, StageSpec, register


def build(ctx):
    n = len(ctx.input("sample")["q"])
    return StageOutput(datasets={"n": Dataset(np.asarray(n), "1", "samples")}, attrs={"n": n}, summary=[("n", str(n))])


register(StageSpec(name="toy_module", build=build, filename="toy_module.h5", inputs=("sample",),
                   required_datasets=("n",), required_attrs=("n",), description="a toy stage module"))
'''


def test_a_stage_is_one_module_of_the_package(tmp_path, copy, cert_cfg, monkeypatch):
    """A module dropped in aerogs_cli/stages is discovered, ordered, given a file name, a
    schema and the generic command, and runs, with nothing else touched."""
    import sys

    from typer.testing import CliRunner

    from aerogs_cli import stages as stage_pkg
    from aerogs_cli.cli import stages as stage_commands

    plug = tmp_path / "plug"
    plug.mkdir()
    (plug / "toy_module.py").write_text(TOY_STAGE)
    monkeypatch.setattr(stage_pkg, "__path__", [*stage_pkg.__path__, str(plug)])
    try:
        assert stage_pkg.discover_stages() == ["aerogs_cli.stages.toy_module"]
        assert stage_pkg.discover_stages() == []  # once
        assert stage_order().index("sample") < stage_order().index("toy_module")
        assert FILENAMES["toy_module"] == "toy_module.h5" and REQUIRED_DATASETS["toy_module"] == ("n",)
        app = typer.Typer()
        stage_commands.register(app)
        res = CliRunner().invoke(app, ["toy_module", "-c", str(CERTIFIED), "--artifacts", str(copy)], env=ENV)
        assert res.exit_code == 0, res.output
        n = len(read_artifact(copy / "samples.h5", "sample")["q"])
        assert int(read_artifact(copy / "toy_module.h5", "toy_module")["n"]) == n
    finally:
        REGISTRY.unregister("toy_module")
        sys.modules.pop("aerogs_cli.stages.toy_module", None)
    assert "toy_module" not in FILENAMES and "toy_module" not in stage_order()


def test_toy_registration_is_gone_afterwards():
    assert "toy" not in REGISTRY and "toy" not in FILENAMES and "toy" not in STAGES


def test_ties_follow_declaration_order(stages):
    """Two stages ready together run in the order they were declared; ``after`` orders
    without passing data (simulate after validate)."""
    stages(toy("toy_z"))
    stages(toy("toy_a"))
    order = stage_order()
    assert order.index("toy_z") < order.index("toy_a")
    assert order.index("validate") < order.index("simulate")
    assert "validate" not in REGISTRY["simulate"].inputs


# --------------------------------------------------------------------------------------
# (d) cycles and unknown stages
# --------------------------------------------------------------------------------------


def test_a_cycle_is_refused(stages):
    stages(toy("toy_a", inputs=("sample", "toy_b")))  # toy_b may come with a later module...
    with pytest.raises(StageGraphError, match="'toy_b', which is not a registered stage"):
        stage_order()  # ...but by first use it must exist
    with pytest.raises(StageGraphError, match="cycle: toy_a -> toy_b -> toy_a"):
        stages(toy("toy_b", inputs=("toy_a",)))
    assert "toy_b" not in REGISTRY
    # an ordering-only edge closes a cycle too
    with pytest.raises(StageGraphError, match="cycle"):
        stages(toy("toy_b", after=("toy_a",)))
    assert "toy_b" not in REGISTRY


def test_an_artifact_made_before_a_new_declaration_is_stale(copy, cert_cfg):
    """validation.h5 as made before validate declared simulate.engine: stale, and says so."""
    import h5py

    with h5py.File(copy / "validation.h5", "r+") as f:  # provenance only: the content hash holds
        sections = json.loads(f.attrs["sections_json"])
        del sections["simulate.engine"]
        f.attrs["sections_json"] = json.dumps(sections, sort_keys=True)
    rows = {r.stage: r for r in status(cert_cfg, copy, verify=True)}
    assert rows["validate"].reasons == ("now also reads config value simulate.engine",)
    assert rows["simulate"].state == "fresh"  # validate is no input of simulate


def test_every_stage_but_simulate_has_the_generic_command():
    """One command per stage, all the generic one (with ``--backend`` and ``--scheduler``)
    except ``simulate``: its own options (controller, comparison, mission on a design) and
    no parallel map, so nothing for a backend to run."""
    import inspect

    from aerogs_cli.cli import stages as stage_commands

    app = typer.Typer()
    stage_commands.register(app)
    params = {(c.name or c.callback.__name__): list(inspect.signature(c.callback).parameters) for c in app.registered_commands}
    assert set(params) == set(stage_order())
    generic = ["config", "artifacts", "allow_stale", "backend", "scheduler"]
    assert {n for n, p in params.items() if p != generic} == {"simulate"}
    assert "backend" not in params["simulate"] and {"config", "artifacts", "allow_stale"} <= set(params["simulate"])
