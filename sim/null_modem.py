"""Two pseudo-terminals joined like a null-modem cable: bytes written on one side come out of the other.

For emulators that must open a serial port themselves (pymodbus' RTU server opens a port path, it does
not take a file descriptor): the emulator opens ``device_port``, the driver opens ``host_port``.
"""

from __future__ import annotations

import os
import select
import threading
import tty


class NullModem:
    """A relay thread copying between the masters of two ptys whose slaves are set raw."""

    def __init__(self) -> None:
        self._pairs = [os.openpty(), os.openpty()]
        for _, slave in self._pairs:
            tty.setraw(slave)
        self.device_port = os.ttyname(self._pairs[0][1])
        self.host_port = os.ttyname(self._pairs[1][1])
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._relay, name="null-modem", daemon=True)

    def start(self) -> NullModem:
        self._thread.start()
        return self

    def _relay(self) -> None:
        a, b = self._pairs[0][0], self._pairs[1][0]
        other = {a: b, b: a}
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([a, b], [], [], 0.05)
                for fd in ready:
                    os.write(other[fd], os.read(fd, 4096))
            except OSError:
                if self._stop.is_set():
                    return
                self._stop.wait(0.01)  # a side closed and not yet reopened: keep the cable up

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        for master, slave in self._pairs:
            for fd in (master, slave):
                try:
                    os.close(fd)
                except OSError:
                    pass
