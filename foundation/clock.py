"""Injected clocks.

Everything that waits (procedures, interlocks, emulator dynamics, the DAQ simulation) takes a
:class:`Clock` instead of calling :mod:`time` directly, so that a simulated campaign can run faster than
real time. Wire timeouts (serial, VISA, Modbus) always stay in real seconds: they protect against a
device that does not answer, which is a real-time property of the link.

Three implementations:

- :class:`SystemClock`: real time (the real rig).
- :class:`ScaledClock`: simulated time running ``speed`` times faster than real time; safe to share
  between threads (the emulators' dynamics run in their own threads).
- :class:`ManualClock`: time advances only when someone sleeps or calls :meth:`ManualClock.advance`;
  for deterministic single-threaded tests.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """What a waiting component needs: the current time and a way to wait."""

    def now(self) -> float:
        """Current time in seconds (monotonic; the origin is arbitrary)."""
        ...

    def sleep(self, duration_s: float) -> None:
        """Wait ``duration_s`` seconds of this clock's time."""
        ...


class SystemClock:
    """Real time: :func:`time.monotonic` and :func:`time.sleep`."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s)


class ScaledClock:
    """Simulated time that runs ``speed`` times faster than real time.

    ``now()`` is ``start_s + speed * (real elapsed)``; ``sleep(d)`` blocks ``d / speed`` real seconds.
    Thread-safe because it holds no mutable state.
    """

    def __init__(self, speed: float = 10.0, start_s: float = 0.0) -> None:
        if not speed > 0:
            raise ValueError(f"clock speed must be > 0, got {speed!r}")
        self.speed = float(speed)
        self._start_s = float(start_s)
        self._real0 = time.monotonic()

    def now(self) -> float:
        return self._start_s + self.speed * (time.monotonic() - self._real0)

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s / self.speed)


class ManualClock:
    """A clock that only moves when told: ``sleep`` advances it at once, without blocking.

    Meant for deterministic tests of procedures run in a single thread. Threads waiting on a
    :class:`ManualClock` do not block either, so do not use it to pace concurrent emulators.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._now = float(start_s)
        self._lock = threading.Lock()

    def now(self) -> float:
        with self._lock:
            return self._now

    def sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            self.advance(duration_s)

    def advance(self, duration_s: float) -> None:
        """Move the clock forward by ``duration_s`` seconds."""
        if duration_s < 0:
            raise ValueError(f"a clock cannot go back: advance({duration_s!r})")
        with self._lock:
            self._now += duration_s


def real_margin_s(clock: Clock, real_s: float) -> float:
    """``real_s`` seconds of real time in ``clock`` time.

    A margin against this process being late (scheduling, a busy machine) is a real-time margin: on a
    :class:`ScaledClock` the same real delay is ``speed`` times longer in clock time, so a margin written
    in clock time would shrink with the speed. A :class:`ManualClock` has no real time: the margin is
    taken as it is.
    """
    return real_s * (clock.speed if isinstance(clock, ScaledClock) else 1.0)
