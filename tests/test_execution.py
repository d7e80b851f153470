"""The one parallel map (``aerogs_cli.execution``): order, progress, thread limits,
worker precedence, and the stages' maps giving the same numbers whatever runs them."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from threadpoolctl import threadpool_info

from aerogs_cli.execution import BACKENDS, LocalExecutor, call_item, host_cores


def _square_after(i, *, delay, offset):
    time.sleep(delay[i])
    return i * i + offset


def _worker_view(i, *, unused=None):
    blas = [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]
    return os.getpid(), max(blas) if blas else None


@pytest.mark.parametrize("n_jobs", [1, 2])
def test_map_returns_item_order_whatever_finishes_first(n_jobs):
    delay = np.array([0.3, 0.0, 0.2, 0.0, 0.1])  # early items finish last
    ex = LocalExecutor(n_jobs=n_jobs)
    assert ex.map(_square_after, range(5), shared={"delay": delay, "offset": 7}) == [7, 8, 11, 16, 23]
    got = dict(ex.imap(_square_after, range(5), shared={"delay": delay, "offset": 0}))
    assert got == {i: i * i for i in range(5)}


def test_progress_counts_items_after_resumed_ones():
    calls = []
    out = LocalExecutor().map(_square_after, [0, 1, 2], shared={"delay": np.zeros(3), "offset": 0}, task="t",
                              progress=lambda *a: calls.append(a), done=4, total=7)  # fmt: skip
    assert out == [0, 1, 4]
    assert calls == [("t", 4, 7), ("t", 5, 7), ("t", 6, 7), ("t", 7, 7)]


def test_an_empty_map_reports_once_and_yields_nothing():
    calls = []
    assert LocalExecutor().map(_square_after, [], progress=lambda *a: calls.append(a), task="t", done=3) == []
    assert calls == [("t", 3, 3)]


def test_workers_precedence_executor_then_stage_then_one():
    assert LocalExecutor().workers() == 1
    assert LocalExecutor().workers(n_jobs=2) == 2  # the stage's own n_jobs
    assert LocalExecutor(n_jobs=1).workers(n_jobs=2) == 1  # [execution] n_jobs wins


def test_two_workers_are_two_processes_with_one_blas_thread_each():
    views = LocalExecutor(n_jobs=2).map(_worker_view, range(6))
    pids = {p for p, _ in views}
    assert os.getpid() not in pids and len(pids) == 2
    if host_cores() <= 2:
        assert {t for _, t in views} <= {1, None}


def test_one_worker_runs_in_this_process_with_the_host_threads():
    views = LocalExecutor(n_jobs=1).map(_worker_view, range(2))
    assert {p for p, _ in views} == {os.getpid()}
    assert call_item(_worker_view, 0, 1, {})[1] in (1, None)


def test_stats_record_every_map():
    ex = LocalExecutor(n_jobs=1)
    ex.map(_square_after, range(3), shared={"delay": np.zeros(3), "offset": 0}, task="squares")
    (st,) = ex.stats
    assert (st.task, st.backend, st.n_items, st.workers, st.transfer_s) == ("squares", "local", 3, 1, 0.0)
    assert st.compute_s >= 0


def test_backends_are_registered_by_name_and_a_taken_name_is_refused():
    from aerogs_cli.execution import register_backend

    assert {"local", "dask"} <= set(BACKENDS)
    local = BACKENDS["local"]
    with pytest.raises(ValueError, match="execution backend 'local' is already registered"):
        register_backend("local", lambda settings: LocalExecutor(n_jobs=1))
    assert BACKENDS["local"] is local


# --------------------------------------------------------------------------------------
# the stages' maps: same numbers whatever the chunks and workers
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def design(pipeline, cert_cfg):
    from aerogs_cli.artifacts import FILENAMES, read_artifact

    return {st: read_artifact(pipeline / FILENAMES[st], st) for st in ("sample", "cluster", "bound", "tune")}


def dense_of(design, cfg, **kw):
    from aerogs_cli.robust.frequency import FrequencyGrid
    from aerogs_cli.validation.checks import dense_beta

    g, b = design["tune"], design["bound"]
    t, v = cfg.tune, cfg.validation
    return dense_beta(g["Kp"], g["Kd"], float(g.attrs["T"]), b["gamma_m"], b["gamma_a"] / float(g.attrs["e_tol"]),
                      FrequencyGrid.of(t), dense_factor=v.dense_factor, n_critical=v.n_critical, **kw)  # fmt: skip


def assert_same_fields(a, b):
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x, y, equal_nan=np.asarray(x).dtype.kind == "f"), name


def test_dense_beta_does_not_depend_on_chunks_or_workers(design, cert_cfg):
    whole = dense_of(design, cert_cfg)
    chunked = dense_of(design, cert_cfg, chunk=5, executor=LocalExecutor(n_jobs=2))
    assert len(whole.beta_dense) == 12
    assert_same_fields(whole, chunked)
    assert np.all(np.isfinite(whole.beta_dense))


def test_monte_carlo_does_not_depend_on_workers(design, cert_cfg):
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.validation.checks import mc_scenarios, monte_carlo

    built = design_of(*(design[s] for s in ("sample", "cluster", "bound", "tune"))).controller("scheduled", cert_cfg)
    v = cert_cfg.validation
    sc = mc_scenarios(cert_cfg, 4, 0.5, v.mc_seed)
    one = monte_carlo(cert_cfg, built, sc, batch=2, executor=LocalExecutor(n_jobs=1))
    two = monte_carlo(cert_cfg, built, sc, batch=2, executor=LocalExecutor(n_jobs=2))
    assert_same_fields(one, two)
    assert np.all(np.isfinite(one.rmse))


def _rare_cluster_batch(i, *, calls_dir=None):
    """A calibration batch in which cluster 1 is rare (about 10 % of 500 states)."""
    rng = np.random.default_rng(i)
    if calls_dir is not None:
        open(os.path.join(calls_dir, f"batch{i}"), "w").close()
    cl = np.where(rng.uniform(size=500) < 0.9, 0, 1)
    return cl, rng.uniform(size=500), rng.uniform(size=500)


def test_calibration_batches_in_parallel_give_the_sequential_result(tmp_path):
    from aerogs_cli.design.calibration import calibrate

    levels = dict(alpha=0.02, delta=0.1, batch=500, max_states=100_000)
    seq = calibrate(_rare_cluster_batch, 2, **levels)
    par = calibrate(_rare_cluster_batch, 2, **levels, executor=LocalExecutor(n_jobs=2),
                    shared={"calls_dir": str(tmp_path)})  # fmt: skip
    assert seq.n_states == par.n_states and seq.n_states % 500 == 0
    for block in ("m", "a"):
        assert_same_fields(getattr(seq, block), getattr(par, block))
    # the workers scored whole rounds of two batches: at most one past the stopping batch
    drawn = len(list(tmp_path.iterdir()))
    assert seq.n_states // 500 <= drawn <= seq.n_states // 500 + 1


def test_centering_states_in_parallel_give_the_sequential_result():
    """The envelope nominal's centering states: batches keyed to their index, the same
    (clusters, eigenvalues) in batch order on one process or two workers."""
    from aerogs_cli.airframe import mass_matrix
    from aerogs_cli.core.config import EnvelopeConfig, ModelConfig
    from aerogs_cli.design.sampling import envelope_states
    from aerogs_cli.validation.coverage import centering_states

    model, env = ModelConfig(), EnvelopeConfig()
    st = envelope_states(env, 2, seed=1)
    M_hat = mass_matrix(model, st.q, st.payload)[:1]
    kw = dict(model=model, envelope=env, batch=150, seed=3, nominals=((None, M_hat), (None, 2.0 * M_hat)))
    seq = centering_states(400, **kw)
    par = centering_states(400, **kw, executor=LocalExecutor(n_jobs=2), n_jobs=2)
    assert len(seq) == len(par) == 2
    for (c1, e1), (c2, e2) in zip(seq, par):
        assert len(c1) == 450  # whole batches
        np.testing.assert_array_equal(c1, c2)
        np.testing.assert_array_equal(e1, e2)
        assert np.all(e1[:, 0] <= e1[:, 1]) and np.all(e1 > 0)
    # a nominal twice as large doubles eig(R M^-1 R)
    np.testing.assert_allclose(seq[1][1], 2.0 * seq[0][1], rtol=1e-10)


def test_blended_mu_bound_does_not_depend_on_chunks_or_workers():
    from aerogs_cli.robust.frequency import FrequencyGrid
    from aerogs_cli.validation.coverage import blended_mu_upper

    rng = np.random.default_rng(5)
    n = 37
    R = rng.normal(size=(n, 6, 6)) * 0.2 + np.eye(6)
    Kp = np.einsum("nij,nkj->nik", R, R) * 100.0  # symmetric positive definite loop gains
    Kd = np.einsum("nij,nkj->nik", R, R) * 15.0
    gm, ga = rng.uniform(0.1, 0.9, n), rng.uniform(0.0, 0.5, n)
    whole = blended_mu_upper(Kp, Kd, 0.01, gm, ga, FrequencyGrid(1e-2, 1e4, 30, 3, 0))
    calls = []
    parts = blended_mu_upper(Kp, Kd, 0.01, gm, ga, FrequencyGrid(1e-2, 1e4, 30, 3, 0), chunk=8, executor=LocalExecutor(n_jobs=2),
                             progress=lambda *a: calls.append(a))  # fmt: skip
    assert np.array_equal(whole, parts) and whole.shape == (n,)
    assert calls[0] == ("validate: blended mu", 0, 5) and calls[-1] == ("validate: blended mu", 5, 5)
    assert np.all(whole > 0) and np.any(whole >= 1) and np.any(whole < 1)


def _budget_and_scenario_threads(i):
    from aerogs_cli.flight.closed_loop import _threads
    from aerogs_cli.execution import thread_budget

    return thread_budget(), _threads(25)


def test_compiled_scenario_threads_follow_the_work_items_thread_budget(monkeypatch):
    from aerogs_cli.execution import thread_budget

    monkeypatch.delenv("AEROGS_THREADS", raising=False)
    assert thread_budget() == host_cores()  # outside a map: the whole host
    assert LocalExecutor(n_jobs=1, threads=1).map(_budget_and_scenario_threads, [0]) == [(1, 1)]
    two = LocalExecutor(n_jobs=2, threads=1).map(_budget_and_scenario_threads, range(4))
    assert two == [(1, 1)] * 4  # "one worker, one core" holds for our C threads too
    assert thread_budget() == host_cores()  # and the budget does not leak out of the item
