"""``--live`` and its options, shared by every command that drives the rig, and the view's lifetime.

The view listens on 127.0.0.1 unless ``--live-address`` says otherwise; any other address needs the
rig's ``[live_view] allow_remote = true`` and TLS (``--live-cert``, ``--live-key``). The URL printed
carries the random token every request must show.
"""

from __future__ import annotations

import argparse
import ipaddress
import signal
import ssl
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from ctc.cli.arguments import bounded, existing_file, listen_address
from foundation.config import RigConfig
from foundation.errors import ConfigError
from foundation.live_feed import LiveFeed

LOOPBACK = "127.0.0.1"


def add_live_options(parser: argparse.ArgumentParser, *, always: bool = False) -> None:
    """``--live`` (unless the command always serves the view) and where the view listens."""
    if not always:
        parser.add_argument("--live", action="store_true",
                            help="serve the operator's live view (a local web page; its URL is printed)")  # fmt: skip
    parser.add_argument("--live-address", type=listen_address, default=LOOPBACK, metavar="ADDR",
                        help="address the live view listens on (default 127.0.0.1; another needs TLS and "
                             "the rig's [live_view] allow_remote)")  # fmt: skip
    parser.add_argument("--live-port", type=bounded(int, 0, 65535), default=0, metavar="PORT",
                        help="its TCP port, 0..65535 (default 0: any free port)")  # fmt: skip
    parser.add_argument("--live-cert", type=existing_file, metavar="CERT.pem", help="TLS certificate (PEM)")
    parser.add_argument("--live-key", type=existing_file, metavar="KEY.pem", help="TLS private key (PEM)")


def is_loopback(address: str) -> bool:
    if address == "localhost":
        return True
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


def tls_context(args: argparse.Namespace, rig: RigConfig) -> ssl.SSLContext | None:
    """The TLS context ``args`` ask for, after the address checks; None for plain HTTP on loopback."""
    address, cert, key = args.live_address, args.live_cert, args.live_key
    if (cert is None) != (key is None):
        raise ConfigError(
            "--live-cert and --live-key: give both (the certificate and its private key) or neither"
        )
    if not is_loopback(address):
        if not rig.live_view.allow_remote:
            raise ConfigError(
                f"--live-address {address}: the live view listens on 127.0.0.1 only, unless the rig file "
                "has [live_view] allow_remote = true"
            )
        if cert is None:
            raise ConfigError(
                f"--live-address {address}: an address other than loopback needs TLS: "
                "--live-cert CERT.pem --live-key KEY.pem"
            )
    if cert is None:
        return None
    context = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    try:
        context.load_cert_chain(cert, key)
    except (ssl.SSLError, OSError) as exc:
        raise ConfigError(
            f"--live-cert {cert} / --live-key {key}: not a usable certificate and key ({exc})"
        ) from None
    return context


def first_ctrl_c(reason: str) -> None:
    """The safe stop of a command without a sitting: what a first Ctrl-C does (SIGINT to this process)."""
    signal.raise_signal(signal.SIGINT)


@contextmanager
def live_view(args: argparse.Namespace, rig: RigConfig, title: str) -> Iterator[LiveFeed | None]:
    """The live feed, served for the duration of the block when ``--live`` (else None)."""
    if not getattr(args, "live", True):
        yield None
        return
    context = tls_context(args, rig)
    from ctc.live.server import LiveServer

    feed = LiveFeed()
    feed.on_stop(first_ctrl_c)
    try:
        server = LiveServer(
            feed, title=title, address=args.live_address, port=args.live_port, ssl_context=context
        )
    except OSError as exc:
        raise ConfigError(
            f"--live-address {args.live_address} --live-port {args.live_port}: cannot listen ({exc.strerror or exc})"
        ) from None
    server.start()
    print(f"live view: {server.url}", file=sys.stderr, flush=True)
    try:
        yield feed
    finally:
        server.close()
