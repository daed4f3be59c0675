"""Interlocks checked continuously while fuel can flow, each tripping the emergency stop with a reason.

Two monitor threads run on the injected clock (``period_s``) from the moment the solenoid may open until
the fuel is verified off: one polls every MFC, the other the flame monitor and the ignition timer (so
no slow or silent MFC delays a flame check). They trip when (limits from the rig's ``[safety]``):

- ``air``: the air flowing is below the least air allowed with the fuel flowing
  (:func:`acquisition.flows.minimum_air_slpm`: rich limit and flashback velocity) while fuel is on;
- ``phi``: the equivalence ratio measured is outside ``phi_min..phi_max`` for longer than
  ``flow_deviation_delay_s`` (the mixture needs a moment to settle after a setpoint change) and
  ``MIN_OFF_POLLS`` polls in a row;
- ``deviation``: an MFC reads off its setpoint by more than ``flow_tolerance_fraction`` for longer than
  ``flow_deviation_delay_s`` and ``MIN_OFF_POLLS`` polls in a row;
- ``communication``: ``max_failed_polls`` of the last ``comm_window_polls`` polls of one MFC failed, a
  reply later than ``late_reply_s`` (real seconds) counting as failed (a sliding window: failures
  spread between good polls still add up); or, for a bus several MFCs share, ``max_failed_polls`` of its
  last ``comm_window_polls`` rounds had a failed poll (a sick bus spreads its failures over its units);
- ``pressure``: the pressure amplitude reported by the recorder exceeds ``max_pressure_amplitude_pa``
  (driver overdrive);
- ``hot_run``: the flame has burnt longer than ``hot_run_max_s`` since the last cool-down break;
- ``flame``: the flame monitor (``RigDevices.flame``, the rig's ``[flame_monitor]``) sees no flame
  while the procedures hold it lit (between the confirmed ignition and the extinguish), so fuel flows
  unburnt;
- ``ignition``: no confirmed flame within ``ignition_timeout_s`` of the solenoid opening
  (:meth:`InterlockMonitor.solenoid_opened`), whatever held the ignition up (a silent MFC, an operator
  who does not answer);
- ``exception``: the check itself raised (a flame monitor that cannot be read while the flame should
  burn included).

Every flame sample the monitor takes while armed is kept (:meth:`InterlockMonitor.flame_log`), so the
run-validity check can tell whether the flame burnt throughout a hot run.

Fuel "can flow" from :meth:`InterlockMonitor.arm` (before the solenoid opens) to :meth:`disarm`
(after the fuel is verified off). The expected setpoints come from the procedures
(:meth:`expect`); readings go to ``on_readings`` (the run file's MFC log).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from acquisition.flows import minimum_air_slpm, stoich_fuel_air
from acquisition.live import publish_flows, publish_pressure, publish_trip
from acquisition.pressure_recorder import peak_amplitude_pa
from foundation.clock import Clock
from foundation.config import RigConfig
from foundation.live_feed import LiveFeed
from instruments.mfc import MFCReading
from instruments.protocols import MFC, FlameSensor

log = logging.getLogger(__name__)

FUEL_ON_SLPM_FRACTION = 0.01
"""Fuel counts as flowing above this fraction of the fuel MFCs' full scale."""

MIN_OFF_POLLS = 3
"""The ``phi`` and ``deviation`` rules trip only on this many polls in a row off, besides their delay: a
monitor thread held up by a busy machine (on a simulated rig the delay passes ``clock_speed`` times
faster than the machine catches up) must not trip on two readings taken seconds apart."""


class CommunicationWindow:
    """Sliding windows of poll outcomes: one per MFC and one per bus shared by several MFCs.

    :meth:`record` takes one round of polls (the failures by MFC name, with why) and returns the reason
    to trip, or None. Polling runs on the interlock thread only; no lock is needed.
    """

    def __init__(self, rig: RigConfig, names: list[str]) -> None:
        self.limit = rig.safety.max_failed_polls
        self.window = rig.safety.comm_window_polls
        self.names = names
        buses: dict[str, list[str]] = {}
        for name in names:
            buses.setdefault(rig.mfc[name].bus if name in rig.mfc else name, []).append(name)
        self.buses = {bus: members for bus, members in buses.items() if len(members) > 1}
        self.reset()

    def reset(self) -> None:
        self._units: dict[str, deque[bool]] = {n: deque(maxlen=self.window) for n in self.names}
        self._buses: dict[str, deque[bool]] = {b: deque(maxlen=self.window) for b in self.buses}

    def record(self, failures: Mapping[str, str]) -> str | None:
        """Add one round; the reason to trip when a unit or a bus has too many failures in its window."""
        for name, outcomes in self._units.items():
            outcomes.append(name in failures)
        for bus, outcomes in self._buses.items():
            outcomes.append(any(name in failures for name in self.buses[bus]))
        rule = f"(safety.max_failed_polls = {self.limit} in comm_window_polls = {self.window})"
        for name, outcomes in self._units.items():
            if sum(outcomes) >= self.limit:
                last = f": {failures[name]}" if name in failures else ""
                return (
                    f"lost communication with mfc.{name}: {sum(outcomes)} of its last {len(outcomes)} polls "
                    f"failed or came late {rule}{last}"
                )
        for bus, outcomes in self._buses.items():
            if sum(outcomes) >= self.limit:
                members = ", ".join(f"mfc.{n}" for n in self.buses[bus])
                return (
                    f"lost communication on the bus {bus} ({members}): {sum(outcomes)} of its last "
                    f"{len(outcomes)} rounds had a failed or late poll {rule}"
                )
        return None


RULES = ("air", "phi", "deviation", "communication", "pressure", "hot_run", "flame", "ignition", "exception")
"""The interlock rules, as the module docstring lists them (a trip's ``kind``)."""

FLAME_LOG_SAMPLES = 200_000
"""Flame samples kept (over five hours at the default 0.1 s period)."""


@dataclass(frozen=True)
class Trip:
    """Why the interlocks tripped."""

    kind: str
    reason: str
    time_s: float


class InterlockMonitor:
    """The interlock thread. ``trip(reason)`` is the emergency stop; it is called at most once."""

    def __init__(
        self,
        rig: RigConfig,
        mfcs: Mapping[str, MFC],
        clock: Clock,
        trip: Callable[[str], object],
        *,
        period_s: float = 0.1,
        on_readings: Callable[[float, dict[str, MFCReading | None]], None] | None = None,
        flame: FlameSensor | None = None,
        feed: LiveFeed | None = None,
    ) -> None:
        self.rig = rig
        self.feed = feed
        """The live view's feed: every poll's flows, each pressure block and the trip go there."""
        self.mfcs = mfcs
        self.clock = clock
        self._trip_action = trip
        self.period_s = period_s
        self.on_readings = on_readings
        self.flame = flame
        self._opened_s: float | None = None
        self._flame_samples: deque[tuple[float, bool]] = deque(maxlen=FLAME_LOG_SAMPLES)
        self.on_flame: Callable[[bool, float], None] | None = None
        """Called with ``(lit, clock time)`` at each change of :meth:`flame_on` (the hot-time ledger)."""
        self.on_burning: Callable[[], None] | None = None
        """Called at every period while the flame is lit (the hot-time ledger's ``burning`` ticks)."""
        self.tripped: Trip | None = None
        self._expected: dict[str, float] = {}
        self._comm = CommunicationWindow(rig, list(mfcs))
        self._off_since: dict[str, float] = {}
        self._off_polls: dict[str, int] = {}
        self._phi_off_since: float | None = None
        self._phi_off_polls = 0
        self._flame_since: float | None = None
        self._hot_before_s = 0.0
        self._pressure_amplitude_pa = 0.0
        self._armed = threading.Event()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._threads: dict[str, threading.Thread] = {}
        """The MFC thread and the flame thread: a slow or silent MFC never delays the flame checks."""
        fuel_scale = sum(u.full_scale_slpm for u in rig.mfc_units("fuel").values())
        self._fuel_on_slpm = FUEL_ON_SLPM_FRACTION * fuel_scale

    # -- what the procedures tell the monitor ----------------------------------------------------
    def expect(self, setpoints: Mapping[str, float]) -> None:
        """The setpoints (SLPM) the MFCs should now read; a change restarts the deviation timers."""
        with self._lock:
            self._expected.update(setpoints)
            for name in setpoints:
                self._off_since.pop(name, None)
                self._off_polls.pop(name, None)
            self._phi_off_since = None
            self._phi_off_polls = 0

    def solenoid_opened(self) -> None:
        """The fuel solenoid has just opened: the flame must be confirmed within ``ignition_timeout_s``."""
        with self._lock:
            self._opened_s = self.clock.now()

    def flame_on(self, lit: bool) -> None:
        """The flame is lit (the hot-run timer runs) or out (it pauses until the next cool-down)."""
        with self._lock:
            now = self.clock.now()
            changed = (self._flame_since is None) == lit
            if lit and self._flame_since is None:
                self._flame_since = now
                self._opened_s = None
            elif not lit and self._flame_since is not None:
                self._hot_before_s += now - self._flame_since
                self._flame_since = None
        if changed:
            log.info("interlocks: flame %s at %.2f s", "lit" if lit else "out", now)
            if self.on_flame is not None:
                self.on_flame(lit, now)

    def resume_hot_time(self, hot_s: float) -> None:
        """Flame time already burnt since the last full cool-down (from the hot-time ledger)."""
        with self._lock:
            self._hot_before_s = float(hot_s)

    def flame_log(self, t0_s: float, t1_s: float) -> list[tuple[float, bool]]:
        """The flame samples ``(clock time s, flame seen)`` taken between ``t0_s`` and ``t1_s``."""
        with self._lock:
            return [(t, lit) for t, lit in self._flame_samples if t0_s <= t <= t1_s]

    @property
    def flame_lit(self) -> bool:
        """True between the confirmed ignition and the extinguish."""
        return self._flame_since is not None

    def cooled(self) -> None:
        """A cool-down break has ended: the hot-run timer starts again from zero."""
        with self._lock:
            self._hot_before_s = 0.0
            if self._flame_since is not None:
                self._flame_since = self.clock.now()

    def hot_elapsed_s(self) -> float:
        """Flame time since the last cool-down break (all flames since then, the current one included)."""
        with self._lock:
            current = 0.0 if self._flame_since is None else self.clock.now() - self._flame_since
            return self._hot_before_s + current

    def report_pressure_amplitude(self, amplitude_pa: float) -> None:
        """The latest pressure amplitude measured (from the recorder's DAQ blocks)."""
        self._pressure_amplitude_pa = float(amplitude_pa)

    def report_pressure(self, pressure_pa: np.ndarray, sample_rate_hz: float | None = None) -> None:
        """A block of pressures ``(samples, sensors)`` just recorded: its amplitude for the pressure rule,
        and the block itself for a flame monitor that listens to the combustion noise (``feed``) and for
        the live view (at ``sample_rate_hz``, by default the rig's DAQ rate)."""
        self.report_pressure_amplitude(peak_amplitude_pa(pressure_pa))
        if self.feed is not None:
            publish_pressure(self.feed, self.rig, pressure_pa, sample_rate_hz)
        feed = getattr(self.flame, "feed", None)
        if feed is not None:
            feed(pressure_pa)

    def arm(self) -> None:
        """Fuel may flow from now on: check continuously."""
        with self._lock:
            self._comm.reset()
            self._off_since.clear()
            self._off_polls.clear()
            self._phi_off_since = None
            self._phi_off_polls = 0
        self._armed.set()
        self._stop.clear()
        for name, check in (("interlocks", self._check_mfcs), ("interlocks-flame", self._check_flame)):
            thread = self._threads.get(name)
            if thread is None or not thread.is_alive():
                thread = threading.Thread(target=self._run, args=(check,), name=name, daemon=True)
                self._threads[name] = thread
                thread.start()

    @property
    def armed(self) -> bool:
        """True while the checks run (from :meth:`arm` to :meth:`disarm`)."""
        return self._armed.is_set() and not self._stop.is_set()

    def rule_states(self) -> dict[str, str]:
        """Each rule's state in words, for the operator (memory only: no device is read)."""
        safety, now = self.rig.safety, self.clock.now()
        tripped = self.tripped
        with self._lock:
            off = {name: now - since for name, since in self._off_since.items()}
            phi_off = None if self._phi_off_since is None else now - self._phi_off_since
            opened = self._opened_s
        idle = "not checked (fuel cannot flow)"
        if not self.armed:
            states = dict.fromkeys(RULES, idle)
        else:
            hot = self.hot_elapsed_s()
            amplitude = self._pressure_amplitude_pa
            states = {
                "air": "ok",
                "phi": "ok"
                if phi_off is None
                else f"outside {safety.phi_min}..{safety.phi_max} for {phi_off:.1f} s",
                "deviation": "ok"
                if not off
                else ", ".join(f"mfc.{n} off for {t:.1f} s" for n, t in off.items()),
                "communication": "ok",
                "pressure": f"{amplitude:.0f} of {safety.max_pressure_amplitude_pa:g} Pa",
                "hot_run": f"{hot:.0f} of {safety.hot_run_max_s:g} s",
                "flame": "flame lit" if self.flame_lit else "no flame expected",
                "ignition": f"waiting for the flame {now - opened:.1f} of {safety.ignition_timeout_s:g} s"
                if opened is not None
                else "ok",
                "exception": "ok",
            }
        if tripped is not None:
            states[tripped.kind] = f"TRIPPED: {tripped.reason}"
        return states

    def disarm(self) -> None:
        """Fuel is verified off: stop checking (the thread waits for the next :meth:`arm`)."""
        self._armed.clear()
        with self._lock:
            self._opened_s = None

    def close(self) -> None:
        """End the threads."""
        self._stop.set()
        self._armed.set()
        for thread in list(self._threads.values()):
            if thread is not threading.current_thread():
                thread.join(timeout=5.0)

    # -- checking ---------------------------------------------------------------------------------
    def _run(self, check: Callable[[], Trip | None]) -> None:
        while not self._stop.is_set():
            self._armed.wait()
            if self._stop.is_set() or self.tripped is not None:
                return
            try:
                check()
            except Exception as exc:  # any failure of the checks is a trip
                self._trip("exception", f"interlock check failed: {type(exc).__name__}: {exc}")
            if self.tripped is not None:
                return
            self.clock.sleep(self.period_s)

    def check(self) -> Trip | None:
        """Apply every rule once (flame first, then the MFC polls); returns the trip (and trips) if one fires."""
        return self._check_flame() or self._check_mfcs()

    def _check_mfcs(self) -> Trip | None:
        """Poll every MFC once and apply the flow, mixture, pressure and hot-run rules."""
        now = self.clock.now()
        readings: dict[str, MFCReading | None] = {}
        failures: dict[str, str] = {}
        late_s = self.rig.safety.late_reply_s
        for name, mfc in self.mfcs.items():
            started = time.monotonic()
            try:
                readings[name] = mfc.read()
            except Exception as exc:
                readings[name] = None
                failures[name] = f"{type(exc).__name__}: {exc}"
            else:
                elapsed_s = time.monotonic() - started
                if elapsed_s > late_s:  # answered, but too late to trust: counts as a failure
                    failures[name] = f"reply after {elapsed_s:.2f} s (safety.late_reply_s = {late_s:g} s)"
        for name, why in failures.items():
            log.warning("interlocks: poll of mfc.%s failed: %s", name, why)
        lost = self._comm.record(failures)
        if lost is not None:
            return self._trip("communication", lost)
        if self.on_readings is not None:
            self.on_readings(now, readings)
        if self.feed is not None:
            with self._lock:
                expected = dict(self._expected)
            publish_flows(self.feed, self.rig, readings, expected)
        return self._apply_rules(now, readings)

    def _check_flame(self) -> Trip | None:
        """Ignition timing from the solenoid, then the flame monitor against the flame the procedures hold lit."""
        now = self.clock.now()
        with self._lock:
            opened = self._opened_s
        timeout = self.rig.safety.ignition_timeout_s
        if opened is not None and not self.flame_lit and now - opened > timeout:
            return self._trip(
                "ignition",
                f"no confirmed flame {now - opened:.1f} s after the fuel solenoid opened, beyond "
                f"{timeout:g} s (safety.ignition_timeout_s)",
            )
        if self.flame_lit and self.on_burning is not None:
            self.on_burning()
        if self.flame is None:
            return None
        now = self.clock.now()  # stamped before the read: a flame seen lit was lit at this time at least
        seen = self.flame.flame_lit()
        if seen is None:
            return None
        with self._lock:
            self._flame_samples.append((now, bool(seen)))
            since = self._flame_since
        if since is not None and not seen:
            return self._trip(
                "flame",
                f"flame lost with fuel flowing: the flame monitor sees no flame {now - since:.1f} s after "
                "the ignition (flame_monitor)",
            )
        return None

    def _apply_rules(self, now: float, readings: Mapping[str, MFCReading | None]) -> Trip | None:
        safety = self.rig.safety
        flows = {n: r.mass_flow_slpm for n, r in readings.items() if r is not None}
        air_names, fuel_names = list(self.rig.mfc_units("air")), list(self.rig.mfc_units("fuel"))
        if all(n in flows for n in air_names + fuel_names):
            air = sum(flows[n] for n in air_names)
            fuel = sum(flows[n] for n in fuel_names)
            if fuel > self._fuel_on_slpm:
                needed = minimum_air_slpm(self.rig, fuel)
                if air < needed:
                    return self._trip(
                        "air",
                        f"air {air:.1f} SLPM below the minimum {needed:.1f} SLPM for {fuel:.2f} SLPM fuel "
                        "(safety.flashback_min_velocity_m_s, phi_max)",
                    )
                phi = fuel / air / stoich_fuel_air(self.rig.gases.fuel) if air > 0 else math.inf
                if not safety.phi_min <= phi <= safety.phi_max:
                    with self._lock:
                        self._phi_off_since = self._phi_off_since if self._phi_off_since is not None else now
                        since = self._phi_off_since
                        self._phi_off_polls += 1
                        polls = self._phi_off_polls
                    if now - since > safety.flow_deviation_delay_s and polls >= MIN_OFF_POLLS:
                        return self._trip(
                            "phi",
                            f"equivalence ratio {phi:.3f} outside {safety.phi_min}..{safety.phi_max} for "
                            f"{now - since:.1f} s (safety.phi_min/phi_max)",
                        )
                else:
                    with self._lock:
                        self._phi_off_since = None
                        self._phi_off_polls = 0
        with self._lock:
            expected = dict(self._expected)
        for name, setpoint in expected.items():
            if name not in flows:
                continue
            tolerance = safety.flow_tolerance_fraction * max(
                setpoint, self.rig.mfc[name].full_scale_slpm * 0.02
            )
            if abs(flows[name] - setpoint) > tolerance:
                with self._lock:
                    since = self._off_since.setdefault(name, now)
                    polls = self._off_polls[name] = self._off_polls.get(name, 0) + 1
                if now - since > safety.flow_deviation_delay_s and polls >= MIN_OFF_POLLS:
                    return self._trip(
                        "deviation",
                        f"mfc.{name} reads {flows[name]:.2f} SLPM, setpoint {setpoint:.2f} SLPM, off by more "
                        f"than {safety.flow_tolerance_fraction:.0%} for {now - since:.1f} s "
                        "(safety.flow_tolerance_fraction, flow_deviation_delay_s)",
                    )
            else:
                with self._lock:
                    self._off_since.pop(name, None)
                    self._off_polls.pop(name, None)
        amplitude = self._pressure_amplitude_pa
        if amplitude > safety.max_pressure_amplitude_pa:
            return self._trip(
                "pressure",
                f"pressure amplitude {amplitude:.0f} Pa above the limit {safety.max_pressure_amplitude_pa:g} Pa "
                "(safety.max_pressure_amplitude_pa)",
            )
        hot = self.hot_elapsed_s()
        if self.flame_lit and hot > safety.hot_run_max_s:
            return self._trip(
                "hot_run",
                f"flame burning {hot:.0f} s, longer than the hot-run limit {safety.hot_run_max_s:g} s "
                "(safety.hot_run_max_s)",
            )
        return None

    def _trip(self, kind: str, reason: str) -> Trip:
        with self._lock:
            if self.tripped is not None:
                return self.tripped
            self.tripped = Trip(kind, reason, self.clock.now())
        log.critical("interlock %s tripped: %s", kind, reason)
        if self.feed is not None:
            publish_trip(self.feed, kind, reason)
        try:
            self._trip_action(f"interlock {kind}: {reason}")
        finally:
            self.flame_on(False)  # the stop has cut the fuel: the flame is out
        return self.tripped
