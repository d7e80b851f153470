"""From the ``[execution]`` section, options and environment to an open :class:`Executor`.

Precedence, highest first: command-line options (``--backend``, ``--scheduler``), then
the environment (``AEROGS_SCHEDULER``, ``AEROGS_TLS_CA_FILE``, ``AEROGS_TLS_CERT``,
``AEROGS_TLS_KEY``), then the config file.  A scheduler address from an option or the
environment selects the ``dask`` backend unless ``--backend local`` is given.

Security checks happen here, before anything connects: a ``tls://`` address needs a CA
and a certificate, TLS files need a ``tls://`` address, and a plain ``tcp://`` address
must be a loopback one unless ``allow_insecure`` is set.  Messages name fields and
files, never their contents.
"""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path
from typing import Mapping
from urllib.parse import urlsplit

from pydantic import ValidationError

from ..core.config import ExecutionConfig
from ..core.errors import ConfigError, ExecutionError, InputError
from .base import BACKENDS, Executor, register_backend

__all__ = [
    "ENV_SCHEDULER",
    "ENV_TLS",
    "resolve_settings",
    "check_address",
    "check_settings",
    "open_executor",
    "DASK_EXTRA",
]

#: How to install what the dask backend needs.
DASK_EXTRA = "pip install 'aerogs[dask]'"

ENV_SCHEDULER = "AEROGS_SCHEDULER"
#: ExecutionConfig field -> environment variable that overrides it
ENV_TLS = {"tls_ca_file": "AEROGS_TLS_CA_FILE", "tls_cert": "AEROGS_TLS_CERT", "tls_key": "AEROGS_TLS_KEY"}


def resolve_settings(settings: ExecutionConfig, *, backend: str | None = None, scheduler: str | None = None,
                     env: Mapping[str, str] | None = None) -> ExecutionConfig:  # fmt: skip
    """The effective execution settings (see the module docstring for the precedence).

    Parameters
    ----------
    settings : ExecutionConfig
        The config file's ``[execution]`` section.
    backend, scheduler : str, optional
        Command-line ``--backend`` and ``--scheduler``.
    env : mapping, optional
        Environment variables (default ``os.environ``).

    Raises
    ------
    InputError
        ``--scheduler`` together with ``--backend local``, or an invalid value.
    """
    env = os.environ if env is None else env
    update: dict = {}
    for field, var in ENV_TLS.items():
        if env.get(var):
            update[field] = env[var]
    address = scheduler or env.get(ENV_SCHEDULER) or None
    if address:
        update["address"] = address
        update["backend"] = "dask"
    if backend is not None:
        if scheduler and backend != "dask":
            raise InputError(f"--scheduler needs the dask backend (got --backend {backend})")
        update["backend"] = backend
    if not update:
        return settings
    try:
        return ExecutionConfig.model_validate({**settings.model_dump(), **update})
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        raise ConfigError(f"invalid execution setting: {loc}: {first['msg']}") from None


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


def _require_distributed() -> None:
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        missing = getattr(exc, "name", None) or "distributed"
        raise ExecutionError(
            f"execution.backend = \"dask\" needs the dask extra ({missing} is not installed): {DASK_EXTRA}"
        ) from None


def check_settings(settings: ExecutionConfig) -> None:
    """Everything about the execution settings that can be checked without connecting,
    checked before any work starts: a known backend, its software installed, and for
    a scheduler address the address and security settings (:func:`check_address`).

    Raises
    ------
    ExecutionError
    """
    if settings.backend not in BACKENDS:
        raise ExecutionError(f"unknown execution backend {settings.backend!r} (one of {', '.join(sorted(BACKENDS))})")
    if settings.backend == "dask":
        _require_distributed()
        if settings.address is not None:
            check_address(settings)


def open_executor(settings: ExecutionConfig) -> Executor:
    """The executor of ``settings.backend`` (connected, workers checked); close it after use.

    Raises
    ------
    ExecutionError
        The backend is not installed, or cannot be reached or used.
    """
    check_settings(settings)
    return BACKENDS[settings.backend](settings)


def _dask_factory(settings: ExecutionConfig) -> Executor:
    _require_distributed()
    from .dask_backend import DaskExecutor

    return DaskExecutor.from_settings(settings)


register_backend("dask", _dask_factory)
