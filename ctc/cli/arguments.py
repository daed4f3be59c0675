"""Argument types of the ``ctc`` options: each refuses a wrong value with what is allowed.

Used as ``type=`` of ``add_argument``. A refusal raises :class:`argparse.ArgumentTypeError`, which the
parser turns into one ``ctc: error: COMMAND: argument --OPTION: ...`` line (see ``ctc.cli.main``), so
the value and the allowed range are named before any device or file is touched.
"""

from __future__ import annotations

import argparse
import math
import os
import string
from collections.abc import Callable
from pathlib import Path

ALICAT_BAUD_RATES = (2400, 9600, 19200, 38400, 57600, 115200)
"""Baud rates an Alicat serial unit offers (Alicat operating manual, "RS-232 / RS-485 communication")."""


def _number(text: str, kind: type) -> float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not {'an integer' if kind is int else 'a number'}"
        ) from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number")
    return value


def bounded(
    kind: type, low: float | None = None, high: float | None = None, *, open_low: bool = False
) -> Callable:
    """A type accepting a finite ``kind`` (int or float) in ``low..high`` (``> low`` when ``open_low``)."""

    def check(text: str) -> float:
        value = _number(text, kind)
        below = low is not None and (value <= low if open_low else value < low)
        if below or (high is not None and value > high):
            if low is not None and high is not None:
                allowed = f"in {'(' if open_low else ''}{low:g}..{high:g}"
            elif low is not None:
                allowed = f"{'>' if open_low else '>='} {low:g}"
            else:
                allowed = f"<= {high:g}"
            raise argparse.ArgumentTypeError(f"{text!r}: must be {allowed}")
        return value

    check.__name__ = f"{kind.__name__}_in_range"
    check.bounds = (kind, low, high, open_low)  # type: ignore[attr-defined]  # what the check allows
    return check


finite_float = bounded(float)
"""Any finite number (a physical quantity whose sign is meaningful: angles, offsets)."""
positive_float = bounded(float, 0.0, open_low=True)
"""A finite number > 0 (timeouts, durations, rates, amplitudes, resolutions)."""
non_negative_float = bounded(float, 0.0)
"""A finite number >= 0."""
positive_int = bounded(int, 1)
"""An integer >= 1 (counts)."""
non_negative_int = bounded(int, 0)
"""An integer >= 0 (worker counts, seeds)."""
tcp_port = bounded(int, 1, 65535)
"""A TCP port number."""
modbus_device_id = bounded(int, 1, 247)
"""A Modbus device (slave) address (Modbus application protocol v1.1b3, section 4.1)."""


def baud_rate(text: str) -> int:
    """One of the Alicat baud rates."""
    value = _number(text, int)
    if value not in ALICAT_BAUD_RATES:
        raise argparse.ArgumentTypeError(
            f"{text!r}: allowed baud rates are {', '.join(map(str, ALICAT_BAUD_RATES))}"
        )
    return value


def unit_id(text: str) -> str:
    """An Alicat ASCII unit ID: one upper-case letter A-Z."""
    if len(text) != 1 or text not in string.ascii_uppercase:
        raise argparse.ArgumentTypeError(f"{text!r}: a unit ID is one letter A-Z")
    return text


def host_port(text: str) -> str:
    """``HOST:PORT`` with a port 1..65535."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r}: expected HOST:PORT with a port 1..65535")
    return text


def listen_address(text: str) -> str:
    """An IPv4 or IPv6 address to listen on, or ``localhost``."""
    import ipaddress

    if text == "localhost":
        return text
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected an IP address such as 127.0.0.1 (or localhost)"
        ) from None


def scheduler_address(text: str) -> str:
    """A dask.distributed address ``tls://HOST:PORT`` or ``tcp://HOST:PORT`` (no user, path or query)."""
    from urllib.parse import urlsplit

    allowed = "expected tls://HOST:PORT or tcp://HOST:PORT (port 1..65535)"
    parts = urlsplit(text if "://" in text else f"tcp://{text}")
    try:
        port = parts.port
    except ValueError:
        port = None
    if (
        parts.scheme not in ("tcp", "tls")
        or not parts.hostname
        or port is None
        or port < 1
        or parts.username is not None
        or "@" in parts.netloc
        or parts.path
        or parts.query
        or parts.fragment
    ):
        raise argparse.ArgumentTypeError(f"{text!r}: {allowed}")
    return text


def existing_file(text: str) -> Path:
    """A path to an existing regular file."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{text!r}: no such file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text!r}: is a directory, a file is needed" if path.is_dir()
                                         else f"{text!r}: not a regular file")  # fmt: skip
    return path


def existing_dir(text: str) -> Path:
    """A path to an existing directory."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(
            f"{text!r}: is not a directory{'' if path.exists() else ' (it does not exist)'}"
        )
    return path


def _writable_parent(path: Path, text: str) -> None:
    """The nearest existing ancestor of ``path`` must be a directory we may write into."""
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text!r}: the directory {parent} is not writable")


def output_file(text: str) -> Path:
    """A file to write: not an existing directory, in a directory that exists or can be made."""
    path = Path(text)
    if not text or path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: is a directory, a file name is needed")
    if path.exists() and not os.access(path, os.W_OK):
        raise argparse.ArgumentTypeError(f"{text!r}: the file is not writable")
    _writable_parent(path, text)
    return path


def output_dir(text: str) -> Path:
    """A directory to write into: an existing directory or one that can be made, never an existing file."""
    path = Path(text)
    if not text:
        raise argparse.ArgumentTypeError("'': a directory name is needed")
    if path.exists():
        if not path.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r}: is a file, a directory is needed")
        if not os.access(path, os.W_OK | os.X_OK):
            raise argparse.ArgumentTypeError(f"{text!r}: the directory is not writable")
        return path
    _writable_parent(path, text)
    return path
