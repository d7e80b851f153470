"""Start a Dask LocalCluster on 127.0.0.1 and keep it up until killed (test helper).

``python -m tests.dask_cluster OUT N_WORKERS [CA CERT KEY]`` writes the scheduler's
address to OUT once the workers are up; with the three PEM files the cluster (scheduler
and workers) speaks only mutual TLS with certificates signed by CA.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

if __name__ == "__main__":
    import distributed
    from distributed.security import Security

    out, n = Path(sys.argv[1]), int(sys.argv[2])
    kw = {}
    if len(sys.argv) > 3:
        ca, cert, key = sys.argv[3:6]
        kw = dict(protocol="tls", security=Security(
            tls_ca_file=ca, tls_scheduler_cert=cert, tls_scheduler_key=key, tls_worker_cert=cert,
            tls_worker_key=key, tls_client_cert=cert, tls_client_key=key, require_encryption=True))  # fmt: skip
    cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL, **kw)  # fmt: skip
    tmp = out.with_suffix(".tmp")
    tmp.write_text(cluster.scheduler_address)
    tmp.replace(out)
    while True:
        time.sleep(3600)
