"""The byte link to an Alicat bus: a serial port, shared and locked among the units on it.

Several units (IDs A-Z) share one RS-485 bus, so every unit object on one port must go through one
:class:`SerialTransport` and take its lock for a whole command/reply exchange; :func:`open_shared`
hands out one transport per port path in this process (reference counted). Two *processes* on one port
still corrupt each other's replies: the port is opened ``exclusive`` so the second one fails.
"""

from __future__ import annotations

import logging
import threading
import time

import serial

from instruments.alicat.errors import AlicatError

log = logging.getLogger(__name__)


class SerialTransport:
    """A serial port with a re-entrant lock; reads return whole CR-terminated lines."""

    def __init__(self, port: str, baud: int = 19200, *, exclusive: bool = True) -> None:
        try:
            self._serial = serial.Serial(
                port, baudrate=baud, bytesize=8, parity="N", stopbits=1, timeout=0.05, exclusive=exclusive
            )
        except (serial.SerialException, OSError) as exc:
            raise AlicatError(f"cannot open serial port {port!r} at {baud} baud: {exc}") from None
        self.port = port
        self.baud = baud
        self.lock = threading.RLock()
        self._buffer = b""
        self._users = 0
        self.discarded_bytes = 0
        """Bytes thrown away by :meth:`drain` (late or unsolicited replies), for diagnostics."""

    def write(self, data: bytes) -> None:
        log.debug("%s <- %r", self.port, data)
        try:
            self._serial.write(data)
            self._serial.flush()
        except (serial.SerialException, OSError) as exc:
            raise AlicatError(f"writing to serial port {self.port!r} failed: {exc}") from None

    def drain(self) -> bytes:
        """Discard whatever is waiting (a late reply to an earlier command, a blank line)."""
        discarded = self._buffer
        self._buffer = b""
        try:
            while waiting := self._serial.in_waiting:
                discarded += self._serial.read(waiting)
        except (serial.SerialException, OSError) as exc:
            raise AlicatError(f"reading serial port {self.port!r} failed: {exc}") from None
        if discarded:
            self.discarded_bytes += len(discarded)
            log.info("%s: discarded %r before a command", self.port, discarded)
        return discarded

    def read_line(self, timeout_s: float) -> bytes | None:
        """The next line without its CR (NUL bytes removed), or None when ``timeout_s`` passes first."""
        deadline = time.monotonic() + timeout_s
        while b"\r" not in self._buffer:
            if time.monotonic() >= deadline:
                return None
            try:
                chunk = self._serial.read(max(1, self._serial.in_waiting))
            except (serial.SerialException, OSError) as exc:
                raise AlicatError(f"reading serial port {self.port!r} failed: {exc}") from None
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\r", 1)
        line = line.replace(b"\x00", b"").replace(b"\n", b"")
        log.debug("%s -> %r", self.port, line)
        return line

    def close(self) -> None:
        self._serial.close()


_SHARED: dict[str, SerialTransport] = {}
_SHARED_LOCK = threading.Lock()


def open_shared(port: str, baud: int = 19200) -> SerialTransport:
    """The one transport of ``port`` in this process (opened on first use); pair with :func:`release`."""
    with _SHARED_LOCK:
        transport = _SHARED.get(port)
        if transport is None:
            transport = _SHARED[port] = SerialTransport(port, baud)
        elif transport.baud != baud:
            raise AlicatError(f"port {port!r} is already open at {transport.baud} baud, not {baud}")
        transport._users += 1
        return transport


def release(transport: SerialTransport) -> None:
    """Give back a transport from :func:`open_shared`; the port closes with its last user."""
    with _SHARED_LOCK:
        transport._users -= 1
        if transport._users <= 0:
            _SHARED.pop(transport.port, None)
            transport.close()
