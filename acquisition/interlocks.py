"""Interlocks checked continuously while fuel can flow, each tripping the emergency stop with a reason.

A monitor thread polls every MFC on the injected clock (``period_s``) from the moment the solenoid may
open until the fuel is verified off, and trips when (limits from the rig's ``[safety]``):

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
- ``exception``: the check itself raised.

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

from acquisition.flows import minimum_air_slpm, stoich_fuel_air
from ctc.clock import Clock
from ctc.config import RigConfig
from instruments.mfc import MFC, MFCReading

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
    ) -> None:
        self.rig = rig
        self.mfcs = mfcs
        self.clock = clock
        self._trip_action = trip
        self.period_s = period_s
        self.on_readings = on_readings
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
        self._thread: threading.Thread | None = None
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

    def flame_on(self, lit: bool) -> None:
        """The flame is lit (the hot-run timer runs) or out (it pauses until the next cool-down)."""
        with self._lock:
            now = self.clock.now()
            if lit and self._flame_since is None:
                self._flame_since = now
            elif not lit and self._flame_since is not None:
                self._hot_before_s += now - self._flame_since
                self._flame_since = None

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

    def arm(self) -> None:
        """Fuel may flow from now on: check continuously."""
        with self._lock:
            self._comm.reset()
            self._off_since.clear()
            self._off_polls.clear()
            self._phi_off_since = None
            self._phi_off_polls = 0
        self._armed.set()
        if self._thread is None or not self._thread.is_alive():
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="interlocks", daemon=True)
            self._thread.start()

    def disarm(self) -> None:
        """Fuel is verified off: stop checking (the thread waits for the next :meth:`arm`)."""
        self._armed.clear()

    def close(self) -> None:
        """End the thread."""
        self._stop.set()
        self._armed.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=5.0)

    # -- checking ---------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            self._armed.wait()
            if self._stop.is_set() or self.tripped is not None:
                return
            try:
                self.check()
            except Exception as exc:  # any failure of the checks is a trip
                self._trip("exception", f"interlock check failed: {type(exc).__name__}: {exc}")
            if self.tripped is not None:
                return
            self.clock.sleep(self.period_s)

    def check(self) -> Trip | None:
        """Poll every MFC once and apply every rule; returns the trip (and trips) when one fires."""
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
        return self._apply_rules(now, readings)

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
        self._trip_action(f"interlock {kind}: {reason}")
        return self.tripped
