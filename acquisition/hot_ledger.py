"""The hot-time ledger: when the flame burnt and when the rig last cooled, kept across processes.

A campaign folder holds ``hot_time.jsonl``: one JSON object a line, appended and fsynced at each event,
so a SIGKILL at any moment loses at most the line being written (a torn last line is skipped on
reading). Events: ``flame_on``, ``flame_off``, ``burning`` (every :data:`TICK_S` clock seconds while the
flame burns: how long it may have burnt when the process died), ``cooled`` (a full cool-down ended).

Each line carries the wall time (``time.time()``), the clock time and a token of the process that wrote
it. A later process maps a line onto its own clock: its own lines by their clock time; another
process's by the wall time elapsed, scaled by the clock's speed (simulated seconds per real second; 1
for the real rig). :meth:`HotTimeLedger.state` then says how long the flame has burnt since the rig was
last cool (a ``cooled`` line, or a flame-out followed by ``cool_down_s`` of no flame) and how much of
the cool-down is still owed. A flame whose ``flame_off`` never came (the process died) counts as
burning until one tick after its last ``burning`` line.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from foundation.clock import Clock

log = logging.getLogger(__name__)

LEDGER_NAME = "hot_time.jsonl"
TICK_S = 5.0
"""Clock seconds between two ``burning`` lines while the flame burns."""


@dataclass(frozen=True)
class HotState:
    """What the ledger says now: flame time since the rig was last cool, and the cool-down still owed."""

    hot_s: float
    cool_down_remaining_s: float
    flame_was_lit: bool
    """The last flame has no ``flame_off`` (the process died with the flame lit)."""


class HotTimeLedger:
    """Appends the flame and cool-down events of one campaign folder (see the module docstring)."""

    def __init__(self, folder: Path, clock: Clock) -> None:
        self.path = Path(folder) / LEDGER_NAME
        self.clock = clock
        self.speed = float(getattr(clock, "speed", 1.0))
        self.token = uuid.uuid4().hex[:12]
        self._lock = threading.Lock()
        self._last_tick_s: float | None = None

    # -- writing ----------------------------------------------------------------------------------
    def _append(self, event: str) -> None:
        now = self.clock.now()
        line = json.dumps({"event": event, "wall_s": time.time(), "clock_s": now, "process": self.token})
        with self._lock:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, (line + "\n").encode("ascii"))
                os.fsync(fd)
            finally:
                os.close(fd)
        log.info("hot-time ledger: %s at %.2f s", event, now)

    def flame(self, lit: bool, _time_s: float | None = None) -> None:
        """The flame lit or went out (the interlock monitor's ``on_flame``)."""
        self._last_tick_s = self.clock.now() if lit else None
        self._append("flame_on" if lit else "flame_off")

    def tick(self) -> None:
        """While the flame burns: a ``burning`` line every :data:`TICK_S` clock seconds."""
        last = self._last_tick_s
        now = self.clock.now()
        if last is not None and now - last >= TICK_S:
            self._last_tick_s = now
            self._append("burning")

    def cooled(self) -> None:
        """A full cool-down has ended: the hot-run timer starts again from zero."""
        self._append("cooled")

    # -- reading ----------------------------------------------------------------------------------
    def events(self) -> list[tuple[str, float]]:
        """``(event, time on this process's clock)`` of every readable line, in order."""
        if not self.path.exists():
            return []
        now, wall = self.clock.now(), time.time()
        out: list[tuple[str, float]] = []
        for number, text in enumerate(
            self.path.read_text(encoding="ascii", errors="replace").splitlines(), 1
        ):
            try:
                entry = json.loads(text)
                event = str(entry["event"])
                if entry["process"] == self.token:
                    t = float(entry["clock_s"])
                else:
                    t = now - (wall - float(entry["wall_s"])) * self.speed
            except (ValueError, KeyError, TypeError):
                log.warning("hot-time ledger %s: line %d unreadable, skipped", self.path, number)
                continue
            out.append((event, t))
        return out

    def state(self, cool_down_s: float) -> HotState:
        """Flame time since the rig was last cool and the cool-down still owed, on this clock."""
        hot_s, lit_since, last_seen, last_end = 0.0, None, None, None
        for event, t in self.events():
            if event == "cooled":
                hot_s, last_end = 0.0, None
            elif event == "flame_on":
                if last_end is not None and t - last_end >= cool_down_s:
                    hot_s = 0.0  # the rig stood cold long enough on its own
                lit_since, last_seen = t, t
            elif event == "burning" and lit_since is not None:
                last_seen = t
            elif event == "flame_off" and lit_since is not None:
                hot_s += t - lit_since
                lit_since, last_end = None, t
        was_lit = lit_since is not None
        if was_lit:  # the process died with the flame lit: it may have burnt until one tick later
            assert last_seen is not None
            last_end = min(last_seen + TICK_S, self.clock.now())
            hot_s += last_end - lit_since
        if last_end is None:
            return HotState(hot_s, 0.0, False)
        remaining = max(0.0, cool_down_s - (self.clock.now() - last_end))
        if remaining == 0.0:
            hot_s = 0.0
        return HotState(hot_s, remaining, was_lit)
