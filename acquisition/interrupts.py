"""Ctrl-C during an acquisition: the first finishes the safe shutdown, the second stops at once.

As QCoDeS' ``DelayedKeyboardInterrupt``: while a view runs, SIGINT does not raise where it lands
(which could be halfway through a setpoint command). The first Ctrl-C is recorded and the sequencer
notices it at its next checkpoint (:meth:`OperatorInterrupt.check`, called between steps and in every
wait): it raises :class:`OperatorStop`, which runs the ordinary shutdown (fuel off first, air kept on)
and closes the current run file as ``aborted``. A second Ctrl-C runs the emergency stop immediately,
from the signal handler, then raises :class:`KeyboardInterrupt`.

Outside the main thread (where signal handlers cannot be installed) it does nothing but
:meth:`request`, which tests and other front ends call to ask for the same safe stop.
"""

from __future__ import annotations

import logging
import signal
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any

log = logging.getLogger(__name__)


class OperatorStop(KeyboardInterrupt):
    """The operator asked to stop (first Ctrl-C): the safe shutdown runs, the run is marked aborted."""


class OperatorInterrupt:
    """Install the two-stage Ctrl-C handler for the duration of a ``with`` block."""

    def __init__(self, emergency_stop: Callable[[str], object]) -> None:
        self.emergency_stop = emergency_stop
        self.count = 0
        self._previous: Any = None
        self._installed = False

    @property
    def requested(self) -> bool:
        return self.count > 0

    def request(self, reason: str = "stop requested") -> None:
        """Ask for the safe stop (what the first Ctrl-C does)."""
        if self.count == 0:
            self.count = 1
            log.warning(
                "%s: finishing the safe shutdown; Ctrl-C again for an immediate emergency stop", reason
            )

    def check(self) -> None:
        """Raise :class:`OperatorStop` when a stop was requested."""
        if self.count:
            raise OperatorStop("operator stop (Ctrl-C)")

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.count == 0:
            self.request("Ctrl-C")
            return
        self.count += 1
        log.critical("second Ctrl-C: emergency stop now")
        self.emergency_stop("second Ctrl-C (operator)")
        raise KeyboardInterrupt("second Ctrl-C: emergency stop")

    def __enter__(self) -> OperatorInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
            self._installed = True
        return self

    def __exit__(self, *exc: object) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, self._previous)
            self._installed = False
