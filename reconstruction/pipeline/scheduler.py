"""Where the pipeline's tasks run: a loopback LocalCluster, or a dask.distributed scheduler.

A scheduler executes the code it is sent (Dask ships tasks and results with pickle), so it must be one
you trust; for any address that is not loopback we insist on TLS with certificates
(``distributed.security.Security``, ``require_encryption=True``). Nothing here listens on a
non-loopback address: the local cluster is bound to 127.0.0.1 with the dashboard off.
"""

from __future__ import annotations

import ipaddress
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from urllib.parse import urlsplit

from reconstruction.pipeline.errors import PipelineError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TlsFiles:
    """Certificate files for a TLS connection to a remote scheduler."""

    ca_file: str
    cert_file: str
    key_file: str


def is_loopback(address: str) -> bool:
    host = urlsplit(address if "://" in address else f"tcp://{address}").hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@contextmanager
def dask_client(address: str | None = None, tls: TlsFiles | None = None, workers: int = 0) -> Iterator:
    """A ``distributed.Client``: to ``address``, or to a new local cluster on 127.0.0.1.

    ``workers = 0``: one in-process worker (threads; starts in well under a second); ``workers >= 1``:
    that many worker processes on loopback.
    """
    from distributed import Client, LocalCluster
    from distributed.security import Security

    if address is None:
        if workers == 0:  # in-process transport (inproc://): no socket at all
            kwargs = dict(processes=False, n_workers=1, threads_per_worker=2)
        else:  # worker processes talk over TCP bound to loopback
            kwargs = dict(
                processes=True, n_workers=workers, threads_per_worker=1, protocol="tcp", host="127.0.0.1"
            )
        with LocalCluster(dashboard_address=None, **kwargs) as cluster, Client(cluster) as client:
            yield client
        return
    scheme = urlsplit(address).scheme if "://" in address else "tcp"
    if not is_loopback(address):
        if tls is None or scheme != "tls":
            raise PipelineError(
                f"--scheduler = {address!r} is not on loopback: use a tls:// address with --tls-ca, --tls-cert and "
                "--tls-key (a scheduler runs our code and sees the data; plain TCP is refused off this machine)"
            )
    security = None
    if tls is not None:
        security = Security(tls_ca_file=tls.ca_file, tls_client_cert=tls.cert_file, tls_client_key=tls.key_file,
                            require_encryption=True)  # fmt: skip
    try:
        client = Client(address, security=security, timeout=30)
    except OSError as exc:
        raise PipelineError(f"--scheduler = {address!r}: cannot connect: {exc}") from None
    with client:
        yield client
