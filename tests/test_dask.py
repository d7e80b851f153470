"""The dask backend on LocalClusters bound to 127.0.0.1, started by the tests.

* identity: Dask with 1, 2 or 3 workers gives the local backend's artifacts bit for bit
  (datasets and ``content_sha256``), through the CLI, and the stages' maps give the same
  numbers with many small chunks;
* faults: a worker SIGKILLed mid-stage (its tasks run again elsewhere; with a single
  worker, the shared data it held are sent again) gives identical gains; the scheduler
  SIGKILLed mid-``tune`` stops the command with one line (exit 2), keeps the finished
  chunks' checkpoints, and a local rerun resumes them and gives identical gains;
* security: mutual TLS with a CA the test makes; a client without the certificate, with
  one of another CA, or over plain tcp:// is refused; with it, identical results;
* staleness: no execution setting makes any stage stale.
"""

from __future__ import annotations

import os
import shutil
import signal
import ssl
import socket
import subprocess
import sys
import time
from pathlib import Path

import distributed
import numpy as np
import pytest

from aerogs_cli.artifacts import FILENAMES, read_artifact
from aerogs_cli.core.config import ExecutionConfig, load_config
from aerogs_cli.core.errors import ExecutionError, InputError
from aerogs_cli.execution import LocalExecutor, open_executor, resolve_settings
from aerogs_cli.execution.dask_backend import DaskExecutor
from aerogs_cli.execution.security import check_address
from aerogs_cli.design.tuning import effort_weight, make_problem, nominal_inertia, tune

from .conftest import CERTIFIED, ROOT
from .helpers import ENV, assert_same_datasets, copy_folder, invoke, one_line, slow_tune_config, variant
from .test_execution import assert_same_fields, dense_of

EXECUTED = ("elbow", "tune", "validate")  # remade by the identity runs


def start_cluster(n: int, **kw) -> distributed.LocalCluster:
    return distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                    dashboard_address="127.0.0.1:0", **kw)  # fmt: skip


def content_hash(path: Path) -> str:
    return read_artifact(path, read_artifact_stage(path)).content_sha256


def read_artifact_stage(path: Path) -> str:
    return {v: k for k, v in FILENAMES.items()}[path.name]


def quick_problem(folder: Path, t):
    c, b = read_artifact(folder / "clusters.h5", "cluster"), read_artifact(folder / "bounds.h5", "bound")
    M_hat = nominal_inertia(c["M_hat"], b["nominal_scale"])
    return make_problem(t, b["gamma_m"], b["gamma_a"], effort_weight(M_hat, str(b.attrs["formulation"])))


def assert_same_tune(a, b):
    assert np.array_equal(a.Kp, b.Kp) and np.array_equal(a.Kd, b.Kd)
    assert np.array_equal(a.history, b.history)
    assert_same_fields(a.final, b.final)


# --------------------------------------------------------------------------------------
# identity: 1, 2, 3 workers
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=[1, 2, 3], ids=lambda n: f"{n}-workers")
def cluster(request):
    with start_cluster(request.param) as c:
        yield c


@pytest.fixture(scope="module")
def dask_run(cluster, pipeline, tmp_path_factory):
    """The quick pipeline's parallel stages remade on the cluster through ``aerogs run --scheduler``."""
    n = len(cluster.workers)
    folder = copy_folder(pipeline, tmp_path_factory.mktemp(f"dask-{n}") / "arts")
    for stage in ("elbow", "tune", "validate"):
        (folder / FILENAMES[stage]).unlink()
    res = invoke("run", "-c", CERTIFIED, "--artifacts", folder, "--scheduler", cluster.scheduler_address)
    assert res.exit_code == 0, res.output
    return folder, res


def test_dask_run_announces_the_cluster_and_what_moved(dask_run, cluster):
    from .helpers import stage_lines

    _, res = dask_run
    # the remade gains have the recorded content hash, so simulate stays fresh and is not rerun
    assert [s for s, _ in stage_lines(res.stdout)] == list(EXECUTED)
    assert f"execution: dask (scheduler {cluster.scheduler_address}, {len(cluster.workers)} worker threads)" in res.stdout
    for task in ("elbow", "tune", "validate: dense beta", "validate: Monte Carlo"):
        assert f"{task} on dask:" in res.stdout, task


@pytest.mark.parametrize("stage", EXECUTED)
def test_dask_gives_identical_datasets_and_content_hash(dask_run, pipeline, stage):
    folder, _ = dask_run
    a, b = pipeline / FILENAMES[stage], folder / FILENAMES[stage]
    assert_same_datasets(a, b)
    assert content_hash(a) == content_hash(b)


def test_dask_maps_with_many_chunks_match_local(cluster, pipeline, cert_cfg):
    """Dense beta in chunks of 3 clusters and Monte Carlo one scenario per task."""
    from aerogs_cli.design.folder import design_of
    from aerogs_cli.validation.checks import mc_scenarios, monte_carlo

    design = {st: read_artifact(pipeline / FILENAMES[st], st) for st in ("sample", "cluster", "bound", "tune")}
    with distributed.Client(cluster, set_as_default=False) as client, DaskExecutor(client, owns_client=False) as ex:
        assert_same_fields(dense_of(design, cert_cfg), dense_of(design, cert_cfg, chunk=3, executor=ex))
        built = design_of(*(design[s] for s in ("sample", "cluster", "bound", "tune"))).controller("scheduled", cert_cfg)
        sc = mc_scenarios(cert_cfg, 3, 0.5, cert_cfg.validation.mc_seed)
        here = monte_carlo(cert_cfg, built, sc, batch=1, executor=LocalExecutor(n_jobs=1))
        there = monte_carlo(cert_cfg, built, sc, batch=1, executor=ex)
        assert_same_fields(here, there)
        dense, mc = ex.stats
        assert (dense.n_items, mc.n_items) == (4, 3)
        assert dense.workers == mc.workers == len(cluster.workers)
        # the controller (samples, lookup tree, gains) is shared data, sent once per worker
        assert mc.shared_bytes > 20_000 and mc.transfer_s > 0


# --------------------------------------------------------------------------------------
# faults: a worker killed mid-stage
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def slow(pipeline, tmp_path_factory):
    """The slow tune (6 chunks of 2 clusters): config, problem, and the local result."""
    cfg = load_config(slow_tune_config(tmp_path_factory.mktemp("slow") / "slow.toml"))
    prob = quick_problem(pipeline, cfg.tune)
    return cfg, prob, tune(cfg.tune, prob, executor=LocalExecutor(n_jobs=1))


def killing_progress(ex: DaskExecutor, pids: dict, killed: list):
    """A progress callback that SIGKILLs a worker busy with a task once the first chunk is in."""

    def progress(task, done, total):
        if done >= 1 and not killed:
            busy = [w for w, keys in ex.client.processing().items() if keys]
            assert busy, "no task running to interrupt"
            os.kill(pids[busy[0]], signal.SIGKILL)
            killed.append(busy[0])

    return progress


@pytest.mark.parametrize("n_workers", [2, 1])
def test_worker_killed_mid_tune_gives_identical_gains(slow, n_workers):
    cfg, prob, ref = slow
    with start_cluster(n_workers) as cluster, distributed.Client(cluster, set_as_default=False) as client, \
            DaskExecutor(client, owns_client=False) as ex:  # fmt: skip
        pids = client.run(os.getpid)
        killed: list = []
        calls = []
        prog = killing_progress(ex, pids, killed)
        res = tune(cfg.tune, prob, executor=ex, progress=lambda *a: (calls.append(a), prog(*a)))
    assert killed and calls[-1] == ("tune", 6, 6)
    assert any("killed by signal" in r or "Restarting worker" in r or "Remove worker" in r for r in ex.log), ex.log
    assert_same_tune(res, ref)
    if n_workers == 1:  # the only copy of the shared data died with the worker: sent again
        assert ex.stats[-1].retried >= 1


# --------------------------------------------------------------------------------------
# faults: the scheduler goes away mid-tune; checkpoints remain, a rerun resumes
# --------------------------------------------------------------------------------------


def spawn_cluster(tmp: Path, n: int, *tls: str) -> tuple[subprocess.Popen, str]:
    """A LocalCluster in its own process group (``tests/dask_cluster.py``): (process, address)."""
    out = tmp / "scheduler.addr"
    proc = subprocess.Popen([sys.executable, "-m", "tests.dask_cluster", str(out), str(n), *tls], cwd=ROOT,
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 60
    while not out.exists():
        assert proc.poll() is None and time.monotonic() < deadline, "the test cluster did not start"
        time.sleep(0.1)
    return proc, out.read_text()


def kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


def test_scheduler_lost_stops_with_one_line_and_a_rerun_resumes(pipeline, slow, tmp_path):
    cfg_path = variant(tmp_path / "slow.toml", {"tune.chunk": 2, "tune.n_jobs": 1, "tune.generations": 40,
                                                "execution.connect_timeout": 2.0}, base=CERTIFIED)  # fmt: skip
    folder = copy_folder(pipeline, tmp_path / "arts")
    (folder / "gains.h5").unlink()
    proc, address = spawn_cluster(tmp_path, 1)
    try:
        cmd = [sys.executable, "-m", "aerogs_cli", "tune", "-c", str(cfg_path), "--artifacts", str(folder),
               "--scheduler", address]  # fmt: skip
        # no progress lines: on a loaded machine tune outlasts the 15 s interval, and the
        # assertion below is about the error, which must stay one line
        env = {**os.environ, **ENV, "AEROGS_PROGRESS_INTERVAL": "3600"}
        run = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)  # fmt: skip
        deadline = time.monotonic() + 120
        while len(list((folder / ".checkpoints").glob("tune-*/chunk-*.npz"))) < 2:
            assert run.poll() is None, run.communicate()
            assert time.monotonic() < deadline, "tune made no progress on the cluster"
            time.sleep(0.05)
        kill_group(proc)
        out, err = run.communicate(timeout=60)
    finally:
        kill_group(proc)
    assert run.returncode == 2, (out, err)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert f"lost the Dask scheduler at {address}" in lines[0] and "rerun to resume" in lines[0]
    kept = list((folder / ".checkpoints").glob("tune-*/chunk-*.npz"))
    assert 2 <= len(kept) < 6
    assert not (folder / "gains.h5").exists()
    # rerun on the local backend: resumes the finished chunks, same gains as never interrupted
    res = invoke("tune", "-c", cfg_path, "--artifacts", folder, "--backend", "local")
    assert res.exit_code == 0, res.output
    assert f"{len(kept)} chunks" in next(ln for ln in res.stdout.splitlines() if "resumed from checkpoint" in ln)
    gains = read_artifact(folder / "gains.h5", "tune")
    ref = slow[2]
    assert np.array_equal(gains["Kp"], ref.Kp) and np.array_equal(gains["Kd"], ref.Kd)


def test_unreachable_scheduler_is_one_line_exit_2(pipeline, tmp_path):
    folder = copy_folder(pipeline, tmp_path / "arts")
    cfg = variant(tmp_path / "c.toml", {"execution.connect_timeout": 1.0})
    with socket.socket() as s:  # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    line = one_line(invoke("tune", "-c", cfg, "--artifacts", folder, "--scheduler", f"tcp://127.0.0.1:{port}"))
    assert f"cannot connect to the Dask scheduler at tcp://127.0.0.1:{port}" in line


# --------------------------------------------------------------------------------------
# security
# --------------------------------------------------------------------------------------


def openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


@pytest.fixture(scope="module")
def pki(tmp_path_factory) -> Path:
    """A test CA and a certificate for 127.0.0.1 signed by it; a second, rogue CA and certificate."""
    d = tmp_path_factory.mktemp("pki")
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    (d / "san.cnf").write_text("subjectAltName=IP:127.0.0.1\n")
    for ca in ("ca", "rogue"):
        openssl("req", "-x509", *ec, "-keyout", f"{ca}.key", "-out", f"{ca}.pem", "-days", "2", "-subj", f"/CN=aerogs test {ca}", cwd=d)
        openssl("req", *ec, "-keyout", f"{ca}-node.key", "-out", f"{ca}-node.csr", "-subj", "/CN=127.0.0.1", cwd=d)
        openssl("x509", "-req", "-in", f"{ca}-node.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key", "-CAcreateserial",
                "-out", f"{ca}-node.pem", "-days", "2", "-extfile", "san.cnf", cwd=d)  # fmt: skip
    return d


@pytest.fixture(scope="module")
def tls_cluster(pki, tmp_path_factory):
    proc, address = spawn_cluster(tmp_path_factory.mktemp("tls"), 2, str(pki / "ca.pem"), str(pki / "ca-node.pem"),
                                  str(pki / "ca-node.key"))  # fmt: skip
    assert address.startswith("tls://127.0.0.1:")
    yield address
    kill_group(proc)


def tls_env(pki: Path, who: str = "ca") -> dict:
    return {"AEROGS_TLS_CA_FILE": str(pki / "ca.pem"), "AEROGS_TLS_CERT": str(pki / f"{who}-node.pem"),
            "AEROGS_TLS_KEY": str(pki / f"{who}-node.key")}  # fmt: skip


def test_tls_address_without_certificates_is_refused_before_connecting(tls_cluster):
    with pytest.raises(ExecutionError, match="needs mutual TLS: set execution.tls_ca_file and execution.tls_cert"):
        open_executor(ExecutionConfig(backend="dask", address=tls_cluster))


def test_tls_scheduler_refuses_a_client_without_a_certificate(tls_cluster, pki):
    """A raw TLS client that trusts the CA but shows no certificate gets no session."""
    host, port = tls_cluster.removeprefix("tls://").split(":")
    ctx = ssl.create_default_context(cafile=str(pki / "ca.pem"))
    ctx.check_hostname = False
    with socket.create_connection((host, int(port)), timeout=10) as raw:
        with pytest.raises((ssl.SSLError, ConnectionError)):
            with ctx.wrap_socket(raw) as tls:
                tls.sendall(b"\x00" * 16)
                if tls.recv(1) == b"":  # TLS 1.3: the refusal arrives after the handshake
                    raise ConnectionError("closed by the scheduler")


@pytest.mark.parametrize("how", ["rogue certificate", "plain tcp"])
def test_tls_scheduler_refuses_wrong_clients(tls_cluster, pki, how):
    if how == "rogue certificate":
        settings = ExecutionConfig(backend="dask", address=tls_cluster, connect_timeout=5, tls_ca_file=str(pki / "ca.pem"),
                                   tls_cert=str(pki / "rogue-node.pem"), tls_key=str(pki / "rogue-node.key"))  # fmt: skip
        match = "TLS handshake refused"
    else:
        settings = ExecutionConfig(backend="dask", address=tls_cluster.replace("tls://", "tcp://"), connect_timeout=5)
        match = "cannot connect to the Dask scheduler"
    with pytest.raises(ExecutionError, match=match):
        open_executor(settings)


def test_tls_client_with_certificate_gets_identical_results_and_no_secret_is_printed(tls_cluster, pki, pipeline, tmp_path,
                                                                                     monkeypatch):  # fmt: skip
    folder = copy_folder(pipeline, tmp_path / "arts")
    (folder / "gains.h5").unlink()
    for k, v in tls_env(pki).items():
        monkeypatch.setenv(k, v)
    res = invoke("tune", "-c", CERTIFIED, "--artifacts", folder, "--scheduler", tls_cluster)
    assert res.exit_code == 0, res.output
    assert f"execution: dask (scheduler {tls_cluster}, 2 worker threads)" in res.stdout
    assert_same_datasets(folder / "gains.h5", pipeline / "gains.h5")
    assert content_hash(folder / "gains.h5") == content_hash(pipeline / "gains.h5")
    # a refused client: one line, and neither key material nor file contents in it
    for k, v in tls_env(pki, "rogue").items():
        if k != "AEROGS_TLS_CA_FILE":
            monkeypatch.setenv(k, v)
    line = one_line(invoke("tune", "-c", CERTIFIED, "--artifacts", folder, "--scheduler", tls_cluster))
    assert "TLS handshake refused" in line
    key_body = (pki / "rogue-node.key").read_text().splitlines()[1]
    assert "PRIVATE KEY" not in line and key_body not in line


def test_plain_tcp_to_another_host_is_refused_unless_allowed():
    with pytest.raises(ExecutionError, match="refusing plain tcp:// to 10.1.2.3"):
        check_address(ExecutionConfig(backend="dask", address="tcp://10.1.2.3:8786"))
    assert check_address(ExecutionConfig(backend="dask", address="tcp://10.1.2.3:8786", allow_insecure=True))[1] is None
    assert check_address(ExecutionConfig(backend="dask", address="127.0.0.1:8786"))[0] == "tcp://127.0.0.1:8786"
    with pytest.raises(ExecutionError, match="plain tcp://; use tls://"):
        check_address(ExecutionConfig(backend="dask", address="tcp://127.0.0.1:8786", tls_ca_file="ca.pem"))
    with pytest.raises(ExecutionError, match="TLS cert file not found"):
        check_address(ExecutionConfig(backend="dask", address="tls://h:1", tls_ca_file=__file__, tls_cert="/nope.pem"))


def test_remote_plain_tcp_refused_by_the_cli_in_one_line(pipeline, tmp_path):
    folder = copy_folder(pipeline, tmp_path / "arts")
    line = one_line(invoke("tune", "-c", CERTIFIED, "--artifacts", folder, "--scheduler", "tcp://10.1.2.3:8786"))
    assert "refusing plain tcp:// to 10.1.2.3" in line


# --------------------------------------------------------------------------------------
# settings: precedence; staleness
# --------------------------------------------------------------------------------------


def test_settings_precedence_option_then_environment_then_file():
    file = ExecutionConfig(backend="local", address="tcp://127.0.0.1:1", n_jobs=2)
    assert resolve_settings(file, env={}) == file
    env = {"AEROGS_SCHEDULER": "tcp://127.0.0.1:2", "AEROGS_TLS_CERT": "c.pem"}
    s = resolve_settings(file, env=env)
    assert (s.backend, s.address, s.tls_cert, s.n_jobs) == ("dask", "tcp://127.0.0.1:2", "c.pem", 2)
    s = resolve_settings(file, scheduler="tcp://127.0.0.1:3", env=env)
    assert (s.backend, s.address) == ("dask", "tcp://127.0.0.1:3")
    assert resolve_settings(file, backend="local", env=env).backend == "local"  # --backend local wins over the env
    with pytest.raises(InputError, match="--scheduler needs the dask backend"):
        resolve_settings(file, backend="local", scheduler="tcp://127.0.0.1:3", env={})


@pytest.mark.parametrize("field,value", [("execution.backend", "dask"), ("execution.n_jobs", 2),
                                         ("execution.address", "tls://cluster.example:8786"),
                                         ("execution.dask_workers", 3), ("execution.connect_timeout", 5.0),
                                         ("execution.threads_per_worker", 1), ("execution.allow_insecure", True)])  # fmt: skip
def test_no_execution_setting_makes_a_stage_stale(pipeline, tmp_path, field, value):
    from aerogs_cli.artifacts import STAGES
    from aerogs_cli.pipeline import status

    cfg = variant(tmp_path / "v.toml", {field: value})
    assert all(r.state == "fresh" and r.reasons == () for r in status(load_config(cfg), pipeline))
    res = invoke("status", "-c", cfg, "--artifacts", pipeline)
    assert res.exit_code == 0, res.output
    rows = [ln for ln in res.stdout.splitlines() if ln.startswith("│")]
    assert {ln.split("│")[1].strip(): ln.split("│")[2].strip() for ln in rows} == {s: "fresh" for s in STAGES}
    res = invoke("run", "-c", cfg, "--artifacts", pipeline)  # nothing to run: no cluster is started
    assert res.exit_code == 0, res.output
    assert "every stage is fresh" in res.stdout and "execution:" not in res.stdout


@pytest.mark.parametrize("text,field", [('backend = "spark"', "execution.backend"), ("n_jobs = 0", "execution.n_jobs"),
                                        ("connect_timeout = nan", "execution.connect_timeout"),
                                        ("connect_timeout = 1e9", "execution.connect_timeout"),
                                        ("dask_workers = 0", "execution.dask_workers"), ("adress = 'x'", "execution.adress")])  # fmt: skip
def test_invalid_execution_settings_exit_2_naming_the_field(tmp_path, text, field):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(f"[execution]\n{text}\n")
    assert field in one_line(invoke("config", "-c", cfg))


def test_dashboard_link_only_when_a_dashboard_answers(cluster):
    with distributed.Client(cluster, set_as_default=False) as client, DaskExecutor(client, owns_client=False) as ex:
        link = ex.dashboard_link
    try:
        import bokeh  # noqa: F401
    except ImportError:
        assert link is None  # the scheduler answers "Dask needs bokeh" or nothing
    else:
        assert link is not None and link.startswith("http")


def test_workers_with_other_versions_are_refused(cluster, monkeypatch):
    from aerogs_cli import _version

    monkeypatch.setattr(_version, "__version__", "0.0.0-other")  # this client, not the workers
    with distributed.Client(cluster, set_as_default=False) as client, DaskExecutor(client, owns_client=False) as ex:
        with pytest.raises(ExecutionError, match=r"runs aerogs \S+ \(here 0.0.0-other\): results would not be reproducible"):
            ex.check_workers(10)
