"""What the procedures of one sitting share: rig, devices, clock, interlocks, stop, prompts, checkpoints.

Every wait of a procedure goes through :meth:`Session.wait` and every step through
:meth:`Session.step`, so an interlock trip (raised here as :class:`EmergencyStopped`), a Ctrl-C
(:class:`~acquisition.interrupts.OperatorStop`) or an injected test fault is noticed within one tick.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from tqdm import tqdm

from acquisition.devices import RigDevices
from acquisition.estop import EmergencyStop
from acquisition.flows import FlowSetpoints
from acquisition.hot_ledger import HotTimeLedger
from acquisition.interlocks import InterlockMonitor
from acquisition.interrupts import OperatorInterrupt
from acquisition.live import poll_flows
from acquisition.mfc_log import MfcLog
from acquisition.protocols import Prompter
from foundation.clock import Clock
from foundation.config import RigConfig
from foundation.errors import SafetyError
from foundation.live_feed import LiveFeed

log = logging.getLogger(__name__)

TICK_S = 0.1
"""Longest wait between two checkpoints, clock seconds."""
LIVE_POLL_S = 1.0
"""While the interlocks are disarmed, a wait reads the MFCs for the live view this often (real seconds)."""


class EmergencyStopped(SafetyError):
    """The emergency stop ran (an interlock tripped); the sequence cannot go on."""


@dataclass
class Session:
    """One sitting at the rig."""

    rig: RigConfig
    devices: RigDevices
    clock: Clock
    monitor: InterlockMonitor
    estop: EmergencyStop
    prompter: Prompter
    interrupt: OperatorInterrupt
    setpoints: FlowSetpoints
    on_step: Callable[[str], None] | None = None
    """Called with the name of every step before it runs (campaign log; tests inject faults here)."""
    progress: bool = True
    mfc_log: MfcLog = field(default_factory=MfcLog)
    """MFC readings waiting to be written into the current run."""
    steps: list[str] = field(default_factory=list)
    ledger: HotTimeLedger | None = None
    """The campaign's hot-time ledger (flame and cool-down times that outlive the process)."""
    cool_down_owed_s: float = 0.0
    """Cool-down still owed before the first lighting of this sitting (from the ledger at its start)."""
    feed: LiveFeed | None = None
    """The live view's feed: each step and each countdown go there."""
    _live_polled_s: float = field(default=-math.inf, init=False, repr=False)

    def checkpoint(self) -> None:
        """Raise if the emergency stop ran or the operator asked to stop."""
        report = self.estop.report
        if report is not None:
            self.estop.wait()  # its steps may still run in the interlock thread
            raise EmergencyStopped(f"emergency stop: {report.reason}")
        self.interrupt.check()

    def step(self, name: str) -> None:
        """Start the step ``name``: checkpoint, log, hook."""
        self.checkpoint()
        self.steps.append(name)
        log.info("step: %s", name)
        if self.feed is not None:
            self.feed.set("step", {"name": name, "number": len(self.steps)})
        if self.on_step is not None:
            self.on_step(name)

    def wait(self, duration_s: float, *, desc: str | None = None) -> None:
        """Wait ``duration_s`` clock seconds, checkpointing every tick; a countdown bar with ``desc``."""
        clock = self.clock
        end = clock.now() + duration_s
        bar = (
            tqdm(
                total=round(duration_s),
                desc=desc,
                unit="s",
                disable=None if self.progress else True,
                bar_format="{desc}: {bar} {remaining} left",
            )
            if desc
            else None
        )
        shown = 0
        try:
            while (now := clock.now()) < end:
                self.checkpoint()
                if self.feed is not None:
                    self._live_tick(desc, end - now, duration_s)
                clock.sleep(min(TICK_S, end - now))
                if bar is not None:
                    done = min(round(duration_s), int(clock.now() - (end - duration_s)))
                    bar.update(done - shown)
                    shown = done
            self.checkpoint()
        finally:
            if bar is not None:
                bar.close()
            if desc and self.feed is not None:
                self.feed.set("wait", {"desc": desc, "remaining_s": 0.0, "total_s": duration_s})

    def _live_tick(self, desc: str | None, remaining_s: float, duration_s: float) -> None:
        """The countdown for the live view; and the flows, which the interlock thread reads only while
        fuel can flow (a cool-down's air, say, is shown too)."""
        assert self.feed is not None
        if desc:
            self.feed.set("wait", {"desc": desc, "remaining_s": remaining_s, "total_s": duration_s})
        if not self.monitor.armed and time.monotonic() - self._live_polled_s >= LIVE_POLL_S:
            self._live_polled_s = time.monotonic()
            poll_flows(self.feed, self.rig, self.devices.mfcs)

    def ask(self, message: str, *, default: bool = True) -> bool:
        """Prompt the operator (checkpointing before and after)."""
        self.checkpoint()
        log.info("prompt: %s", message)
        answer = self.prompter.ask(message, default=default)
        self.checkpoint()
        return answer
