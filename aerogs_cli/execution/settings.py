"""From the ``[execution]`` section, options and environment to an open :class:`Executor`.

Precedence, highest first: command-line options (``--backend``, ``--scheduler``), then
the environment (``AEROGS_SCHEDULER``, ``AEROGS_TLS_CA_FILE``, ``AEROGS_TLS_CERT``,
``AEROGS_TLS_KEY``), then the config file.  A scheduler address from an option or the
environment selects the ``dask`` backend unless ``--backend local`` is given.

Security checks (:mod:`.security`) happen before anything connects: a ``tls://`` address needs a CA
and a certificate, TLS files need a ``tls://`` address, and a plain ``tcp://`` address
must be a loopback one unless ``allow_insecure`` is set.  Messages name fields and
files, never their contents.
"""

from __future__ import annotations

import os
from typing import Mapping

from pydantic import ValidationError

from ..core.config import ExecutionConfig
from ..core.errors import ConfigError, ExecutionError, InputError
from .base import BACKENDS, Executor, register_backend
from .security import check_address

__all__ = [
    "ENV_SCHEDULER",
    "ENV_TLS",
    "resolve_settings",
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
