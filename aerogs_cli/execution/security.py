"""The security of a Dask scheduler address, checked before anything connects: a
``tls://`` address needs a CA and a certificate, TLS files need a ``tls://`` address, and
a plain ``tcp://`` address must be a loopback one unless ``allow_insecure`` is set.
Messages name fields and files, never their contents.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path
from urllib.parse import urlsplit

from ..core.config import ExecutionConfig
from ..core.errors import ExecutionError

__all__ = ["check_address"]


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_address(settings: ExecutionConfig) -> tuple[str, dict | None]:
    """Validate the scheduler address and its security settings before connecting.

    Returns
    -------
    address : str
    tls : dict or None
        ``{"ca_file", "cert", "key"}`` paths for a ``tls://`` address, else None.

    Raises
    ------
    ExecutionError
        An unknown protocol, a ``tls://`` address without CA or certificate, a missing
        TLS file, TLS files with a ``tcp://`` address, or a plain ``tcp://`` address on
        another host without ``allow_insecure``.
    """
    address = settings.address or ""
    if "://" not in address:
        address = "tcp://" + address
    parts = urlsplit(address)
    scheme, host = parts.scheme, parts.hostname or ""
    if scheme not in ("tcp", "tls") or not host:
        raise ExecutionError(f"scheduler address {settings.address!r}: expected tcp://host:port or tls://host:port")
    tls_fields = {"ca_file": settings.tls_ca_file, "cert": settings.tls_cert, "key": settings.tls_key}
    given = {k: v for k, v in tls_fields.items() if v}
    if scheme == "tcp":
        if given:
            raise ExecutionError(f"TLS files are set but the scheduler address {address} is plain tcp://; use tls://")
        if not _is_loopback(host) and not settings.allow_insecure:
            raise ExecutionError(
                f"refusing plain tcp:// to {host}: an unauthenticated scheduler lets anyone run code on its workers; "
                "use tls:// with certificates (execution.tls_ca_file, tls_cert, tls_key) or set execution.allow_insecure"
            )
        return address, None
    missing = [name for key, name in (("ca_file", "execution.tls_ca_file"), ("cert", "execution.tls_cert")) if key not in given]
    if missing:
        raise ExecutionError(
            f"the tls:// scheduler {address} needs mutual TLS: set {' and '.join(missing)} "
            "(or AEROGS_TLS_CA_FILE, AEROGS_TLS_CERT, AEROGS_TLS_KEY)"
        )
    for name, path in given.items():
        if not Path(path).is_file():
            raise ExecutionError(f"TLS {name.replace('_', ' ')} file not found: {path}")
    return address, {"ca_file": given["ca_file"], "cert": given["cert"], "key": given.get("key")}
