"""The normally closed fuel shut-off solenoid behind a relay with a heartbeat (watchdog) input.

The relay energises the solenoid only while its heartbeat input keeps toggling; without a rising edge
for the relay's watchdog time it drops out and the solenoid closes. So a killed, hung or crashed
process closes the fuel in hardware. :class:`FuelSolenoid` runs the heartbeat in a thread while fuel
may flow: :meth:`FuelSolenoid.open` starts it, :meth:`FuelSolenoid.close` stops it and drives the line
low. Closing never depends on the heartbeat thread being alive, and never raises before the heartbeat
has stopped: the worst a failed close can do is leave the relay to drop out by its watchdog.

The heartbeat and the watchdog are real-time things on every rig, simulated or not: the heartbeat guards
against a process that is not running, and how late a busy machine schedules a thread does not shrink
when a simulated clock runs faster. So the period is in real seconds and the thread is paced by
:func:`time.monotonic`, never by the rig's clock (the simulated relay counts its watchdog in real time
too: ``docs/safety.md``).
"""

from __future__ import annotations

import logging
import threading
import time

from instruments.protocols import DigitalLine

log = logging.getLogger(__name__)


class FuelSolenoid:
    """Heartbeat driver of the fuel solenoid's relay on one digital line.

    ``heartbeat_period_s`` is the period of the square wave (one rising edge per period) in real seconds;
    it must be well below the relay's watchdog time (the config checks that).
    """

    def __init__(self, line: DigitalLine, heartbeat_period_s: float) -> None:
        if not heartbeat_period_s > 0:
            raise ValueError(f"heartbeat_period_s = {heartbeat_period_s!r}: must be > 0")
        self.line = line
        self.heartbeat_period_s = heartbeat_period_s
        self._stop = threading.Event()
        self._first_edge = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.fault: BaseException | None = None
        """The error that stopped the heartbeat, if one did (the relay then closes by itself)."""
        self.worst_gap_real_s = 0.0
        """The longest real time between two rising edges written in the last train (its jitter shows how
        much of the relay's watchdog margin a busy machine uses up)."""

    @property
    def is_open(self) -> bool:
        """True while the heartbeat runs (the relay holds the solenoid open)."""
        thread = self._thread
        return thread is not None and thread.is_alive()

    def open(self) -> None:
        """Start the heartbeat and return once its first rising edge is written (the relay energises and
        the solenoid opens), so that whatever the caller does next comes after the opening. Raises the
        error that stopped the heartbeat before that edge (the line stays low: nothing opened)."""
        with self._lock:
            if self.is_open:
                return
            self.fault = None
            self.worst_gap_real_s = 0.0
            self._stop.clear()
            self._first_edge.clear()
            self._thread = threading.Thread(target=self._beat, name="solenoid-heartbeat", daemon=True)
            self._thread.start()
            self._first_edge.wait()
            if self.fault is not None:
                raise self.fault
        log.info("fuel solenoid: heartbeat started on %s", self.line.name)

    def close(self) -> None:
        """Stop the heartbeat and drive the line low: the relay drops out and the fuel closes."""
        self._stop.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=max(1.0, 2 * self.heartbeat_period_s))
        self._thread = None
        try:
            self.line.write(False)
        except Exception as exc:  # the heartbeat has stopped: the watchdog closes the relay anyway
            log.error(
                "fuel solenoid: driving %s low failed (%s); the relay's watchdog closes it",
                self.line.name,
                exc,
            )
        log.info(
            "fuel solenoid: closed (worst heartbeat gap %.0f ms of real time)", 1000 * self.worst_gap_real_s
        )

    def _beat(self) -> None:
        """Toggle the line every half period on a real-time schedule (a late edge does not push the
        following ones later; after a stall the schedule restarts from now)."""
        half = self.heartbeat_period_s / 2.0
        level = False
        last_rising: float | None = None
        due = time.monotonic()
        try:
            while not self._stop.is_set():
                level = not level
                self.line.write(level)
                self._first_edge.set()
                now = time.monotonic()
                if level:
                    if last_rising is not None:
                        self.worst_gap_real_s = max(self.worst_gap_real_s, now - last_rising)
                    last_rising = now
                due = max(due + half, now)
                self._stop.wait(due - now)
        except Exception as exc:
            self.fault = exc
            log.error("fuel solenoid: heartbeat stopped by %s; the relay drops out", exc)
        finally:
            self._first_edge.set()  # open() waits for the first edge, or for this end

    def __enter__(self) -> FuelSolenoid:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
