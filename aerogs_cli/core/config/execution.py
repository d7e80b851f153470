"""``[execution]``: where work runs (never changes a result)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from .types import Flag, Real, Section, Text, Whole

__all__ = ["ExecutionConfig"]


class ExecutionConfig(Section):
    """Where the stages' parallel maps run (elbow's K values, tune's cluster chunks,
    validate's dense-beta chunks and Monte Carlo batches).  No stage depends on this
    section: changing it never makes an artifact stale, and every backend gives the
    same artifacts bit for bit.

    Attributes
    ----------
    backend : {"local", "dask"}
        ``local``: joblib worker processes on this host.  ``dask``: a Dask
        ``distributed`` cluster, the one at ``address`` or, without one, a
        ``LocalCluster`` of ``dask_workers`` processes on 127.0.0.1 started for the run.
    n_jobs : int, optional
        Local worker processes for every stage; when unset each stage's own ``n_jobs``
        (``[elbow]``, ``[tune]``, ``[validate]``) applies.  Ignored by ``dask``.
    threads_per_worker : int, optional
        BLAS threads per task; unset: ``host cores // n_jobs`` locally, 1 on Dask.
    address : str, optional
        Scheduler address, ``tcp://host:8786`` or ``tls://host:8786``.  The
        ``--scheduler`` option, then the ``AEROGS_SCHEDULER`` environment variable,
        take precedence (either selects the ``dask`` backend).
    dask_workers : int
        Worker processes of the LocalCluster started when ``dask`` has no address.
    connect_timeout : float
        Seconds to wait for the scheduler when connecting, and to wait for it to come
        back after a lost connection before the stage stops, s.
    tls_ca_file, tls_cert, tls_key : str, optional
        PEM files for mutual TLS (CA, this client's certificate and its key; the key may
        be inside the certificate file).  ``AEROGS_TLS_CA_FILE``, ``AEROGS_TLS_CERT``,
        ``AEROGS_TLS_KEY`` take precedence.  Required by a ``tls://`` address.
    allow_insecure : bool
        Allow a plain ``tcp://`` scheduler on another host (Dask moves pickled code:
        anyone who reaches an unauthenticated scheduler can run code on its workers and
        send pickles to this client).  Loopback addresses are always allowed.
    """

    # strict like every other section (``"yes"`` is not true, ``"2"`` not 2): a security
    # setting above all
    backend: Literal["local", "dask"] = "local"
    n_jobs: Annotated[Whole, Field(ge=1, le=1024)] | None = None
    threads_per_worker: Annotated[Whole, Field(ge=1, le=1024)] | None = None
    address: Annotated[Text, Field(min_length=1, max_length=512)] | None = None
    dask_workers: Annotated[Whole, Field(ge=1, le=1024)] = 2
    connect_timeout: Annotated[Real, Field(gt=0, le=3600)] = 20.0
    tls_ca_file: Annotated[Text, Field(min_length=1, max_length=4096)] | None = None
    tls_cert: Annotated[Text, Field(min_length=1, max_length=4096)] | None = None
    tls_key: Annotated[Text, Field(min_length=1, max_length=4096)] | None = None
    allow_insecure: Flag = False
