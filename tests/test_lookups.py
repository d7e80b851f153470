"""A new scheduler lookup is one module plus its test: the toy lookup here (the samples
vote keyed on the joint angles and the raw payload [m_p, a, b, c], velocities left out) is registered the way a module
of ``aerogs_cli/design/lookups/`` registers, and then the config accepts it, the Python
law searches in its key (checked by brute force) and the C law flies it with the same
clusters; unregistered, the config refuses it again."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from aerogs_cli.core.config import SchedulerConfig
from aerogs_cli.core.errors import InputError
from aerogs_cli.design.lookups import REGISTRY, LookupKind, register
from aerogs_cli.design.scheduler import ScheduleLookup

_SLOTS = [0, 1, 8, 9, 10, 11]  # eps1, eps2, m_p, a, b, c


class _Static(LookupKind):
    def key(self, schedule):
        s = np.atleast_2d(np.asarray(schedule, float))
        out = np.zeros_like(s)
        out[:, _SLOTS] = s[:, _SLOTS]
        return out


TOY = _Static("toy-static", "samples", (0, 1) + (None,) * 6 + (8, 9, 10, 11), own_range=True,
              doc="samples vote on the joint angles and the raw payload")  # fmt: skip


@pytest.fixture
def toy():
    register(TOY)
    yield TOY
    REGISTRY.unregister(TOY.name)


def test_the_builtins_are_registered_and_a_taken_name_is_refused():
    assert {"centroids", "samples", "dynamics"} <= set(REGISTRY)
    assert REGISTRY["centroids"].searches == "centroids" and REGISTRY["dynamics"].own_range
    with pytest.raises(ValueError, match="already registered"):
        register(LookupKind("samples", "samples", tuple(range(12))))
    with pytest.raises(ValueError, match="searches must be one of"):
        LookupKind("bad", "voronoi", tuple(range(12)))
    with pytest.raises(ValueError, match="only a samples lookup"):
        LookupKind("bad", "centroids", tuple(range(12)), own_range=True)


def test_the_config_accepts_exactly_the_registered_lookups(toy):
    assert SchedulerConfig(lookup=toy.name).lookup == toy.name
    REGISTRY.unregister(toy.name)
    with pytest.raises(ValidationError, match="unknown scheduler lookup 'toy-static'"):
        SchedulerConfig(lookup=toy.name)
    with pytest.raises(InputError, match="unknown scheduler lookup"):
        ScheduleLookup(np.zeros(12), np.ones(12), np.zeros((2, 12)), np.ones(12), lookup=toy.name, k=1, eps=1e-6,
                       n_candidates=4)  # fmt: skip


def test_the_python_law_searches_the_toy_key(toy):
    """Brute force: the k distinct clusters whose nearest training samples are nearest in
    (eps1, eps2, m_p, a, b, c) scaled by the training range and weighted; the velocities do
    not matter."""
    rng = np.random.default_rng(5)
    n, K, k = 300, 7, 3
    sched = rng.uniform(-1, 1, (n, 12))
    labels = rng.integers(0, K, n)
    w = rng.uniform(0.5, 2.0, 12)
    lk = ScheduleLookup(np.full(12, -1.0), np.ones(12), np.zeros((K, 12)), w, lookup=toy.name, k=k, eps=1e-6,
                        samples_schedule=sched, labels=labels, n_candidates=8)  # fmt: skip
    assert lk.training[0] is sched and lk.training[1] is labels
    query = rng.uniform(-1.2, 1.2, (50, 12))
    lo, hi = sched[:, _SLOTS].min(axis=0), sched[:, _SLOTS].max(axis=0)
    z = (sched[:, _SLOTS] - lo) / (hi - lo) * w[_SLOTS]
    zq = (query[:, _SLOTS] - lo) / (hi - lo) * w[_SLOTS]
    D = np.linalg.norm(zq[:, None] - z[None], axis=2)
    Dc = np.stack([D[:, labels == c].min(axis=1) for c in range(K)], axis=1)
    nb = lk.query(query)
    np.testing.assert_array_equal(nb.clusters, np.argsort(Dc, axis=1, kind="stable")[:, :k])
    np.testing.assert_allclose(nb.distances, np.sort(Dc, axis=1)[:, :k], rtol=1e-12)
    other = query.copy()
    other[:, 2:8] += 0.3  # velocities: not in the key
    np.testing.assert_array_equal(lk.query(other).clusters, nb.clusters)


def test_the_c_law_flies_the_toy_lookup(toy, pipeline):
    """The C tables take the key from the lookup's c_sources: same clusters and Q as the
    Python law on states near the certified scenario."""
    from aerogs_cli.core.config import load_config
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.flight import CDesign, CompiledLaw, law_tables, read_design_artifacts

    from .conftest import ROOT
    from .test_compiled import _trajectory_states

    cfg = load_config(ROOT / "tests" / "certified.toml")
    cfg = cfg.model_copy(update={"scheduler": cfg.scheduler.model_copy(update={"lookup": toy.name})})
    arts = read_design_artifacts(pipeline)
    bc = design_of(**arts).controller("scheduled", cfg)
    tab = law_tables(bc.controller, cfg.model, saturation=True, T=cfg.tune.T, dt=1 / cfg.simulate.control_rate,
                     samples_schedule=arts["samples"]["schedule"], labels=arts["clusters"]["labels"])  # fmt: skip
    assert tab.lookup.mode == toy.name and list(tab.lookup.key_source) == [0, 1, 8, 9, 10, 11]
    x = _trajectory_states(cfg, n=200)
    ref = bc.controller.batch(*x)
    got = CompiledLaw(CDesign(tab)).batch(*x)
    np.testing.assert_array_equal(np.sort(got.clusters, axis=1), np.sort(ref.clusters, axis=1))
    assert float(np.max(np.abs(got.Q - ref.Q)) / np.max(np.abs(ref.Q))) < 1e-12
