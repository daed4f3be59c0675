"""What acquisition publishes on the live feed (``foundation.live_feed``), and the sampler of a sitting.

Topics (each value plain data, handed over and never changed afterwards):

- ``mfc``: per MFC ``flow_slpm`` and ``setpoint_slpm`` (the one the interlocks expect, else the unit's),
  with the mixture's ``phi`` and ``bulk_velocity_m_s`` (from :func:`publish_flows`, at every poll);
- ``interlocks``: per rule its state in words, ``armed``, and ``trip`` (kind, reason) once one tripped;
  ``solenoid``: open, heartbeat period and worst gap, fault; ``hot``: flame time since the last
  cool-down against the hot-run limit (all three from :class:`SittingSampler`, a few times a second,
  reading memory only: it never touches a device);
- ``trip``: the last trip's kind and reason (kept across sittings);
- ``step``: the sitting's current step and its number; ``wait``: a countdown (its name, seconds left);
- ``pressure``: the last block of pressures ``(samples, sensors)`` Pa with its rate and sensor names;
- ``forcing``: the generator's channels as last set; ``tuning`` (history): one entry per tuning record
  (A+, A-, spin ratio, nodal angle, the target); ``frame``: the camera's last downloaded frame.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from acquisition.flows import stoich_fuel_air, total_slpm_for_velocity
from foundation.config import RigConfig
from foundation.live_feed import LiveFeed
from instruments.mfc import MFCReading
from instruments.protocols import MFC

if TYPE_CHECKING:
    from acquisition.session import Session
    from acquisition.tuning import TuningStep, TuningTarget

log = logging.getLogger(__name__)

SAMPLE_PERIOD_S = 0.25
"""Real seconds between two samples of a sitting's state."""


def flow_summary(
    rig: RigConfig, readings: Mapping[str, MFCReading | None], expected: Mapping[str, float]
) -> dict[str, Any]:
    """The ``mfc`` topic: every MFC's flow against its setpoint, the mixture's phi and bulk velocity."""
    units: dict[str, dict[str, float | None]] = {}
    for name, reading in readings.items():
        own = None if reading is None else reading.setpoint_slpm
        units[name] = {
            "flow_slpm": None if reading is None else reading.mass_flow_slpm,
            "setpoint_slpm": expected.get(name, own),
        }
    flows = {n: u["flow_slpm"] for n, u in units.items()}
    air = [flows.get(n) for n in rig.mfc_units("air")]
    fuel = [flows.get(n) for n in rig.mfc_units("fuel")]
    phi = velocity = None
    if air and None not in air and None not in fuel:
        air_slpm, fuel_slpm = sum(air), sum(fuel)  # type: ignore[arg-type]
        if air_slpm > 0:
            phi = fuel_slpm / air_slpm / stoich_fuel_air(rig.gases.fuel)
        velocity = (air_slpm + fuel_slpm) / total_slpm_for_velocity(rig, 1.0)
    return {"units": units, "phi": phi, "bulk_velocity_m_s": velocity}


def publish_flows(
    feed: LiveFeed, rig: RigConfig, readings: Mapping[str, MFCReading | None], expected: Mapping[str, float]
) -> None:
    feed.set("mfc", flow_summary(rig, readings, expected))


def poll_flows(feed: LiveFeed, rig: RigConfig, mfcs: Mapping[str, MFC]) -> None:
    """Read every MFC once and publish the flows against each unit's own setpoint (for the live view
    while no interlock thread polls them); a unit that does not answer shows as such, never raises."""
    readings: dict[str, MFCReading | None] = {}
    for name, mfc in mfcs.items():
        try:
            readings[name] = mfc.read()
        except Exception as exc:
            log.warning("live view: mfc.%s did not answer: %s", name, exc)
            readings[name] = None
    publish_flows(feed, rig, readings, {})


def publish_pressure(
    feed: LiveFeed, rig: RigConfig, pressure_pa: np.ndarray, sample_rate_hz: float | None
) -> None:
    """A block of pressures just recorded (kept by reference: the recorder never changes it again)."""
    feed.set(
        "pressure",
        {
            "pressure_pa": pressure_pa,
            "sample_rate_hz": float(sample_rate_hz or rig.daq.sample_rate_hz),
            "sensors": [s.name for s in rig.sensors],
        },
    )


def publish_trip(feed: LiveFeed, kind: str, reason: str) -> None:
    feed.set("trip", {"kind": kind, "reason": reason})


def publish_tuning_record(feed: LiveFeed, target: TuningTarget, step: TuningStep) -> None:
    """One tuning record: the two waves, the spin ratio and the nodal angle, with the target."""
    feed.append(
        "tuning",
        {
            "index": step.index,
            "kind": step.kind,
            "a_plus_pa": finite_or_none(step.a_plus_pa),
            "a_minus_pa": finite_or_none(step.a_minus_pa),
            "spin_ratio": finite_or_none(step.spin_ratio),
            "amplitude_pa": finite_or_none(step.amplitude_pa),
            "nodal_angle_deg": finite_or_none(step.nodal_angle_deg),
            "target_sr": target.spin_ratio,
            "target_amplitude_pa": target.amplitude_pa,
            "freq_hz": target.freq_hz,
        },
    )


class ForcingTap:
    """A forcing device whose channel settings, as last set, go to the live feed's ``forcing`` topic.

    Every call reaches the device unchanged; what is published is what was asked of the device after
    it accepted it (an exception publishes nothing).
    """

    def __init__(self, target: Any, feed: LiveFeed) -> None:
        self.target = target
        self._feed = feed
        self._channels: dict[int, dict[str, Any]] = {}
        self._lock = threading.Lock()

    def set_channel(self, channel: int, **settings: Any) -> None:
        self.target.set_channel(channel, **settings)
        with self._lock:
            state = self._channels.setdefault(channel, {"freq_hz": None, "amplitude_vpp": None,
                                                        "phase_deg": None, "output": False})  # fmt: skip
            state.update({k: v for k, v in settings.items() if v is not None})
            self._feed.set("forcing", {c: dict(v) for c, v in sorted(self._channels.items())})

    def outputs_off(self) -> None:
        try:
            self.target.outputs_off()
        finally:  # best effort on every channel: shown off unless a read-back says otherwise
            with self._lock:
                for state in self._channels.values():
                    state["output"] = False
                self._feed.set("forcing", {c: dict(v) for c, v in sorted(self._channels.items())})

    def __getattr__(self, attr: str) -> Any:
        return getattr(self.target, attr)


def sample_sitting(feed: LiveFeed, s: Session) -> None:
    """Publish the sitting's interlocks, solenoid and hot time (memory only, no device is touched)."""
    monitor, safety = s.monitor, s.rig.safety
    tripped = monitor.tripped
    feed.set(
        "interlocks",
        {
            "armed": monitor.armed,
            "rules": monitor.rule_states(),
            "trip": None if tripped is None else {"kind": tripped.kind, "reason": tripped.reason},
        },
    )
    solenoid = s.devices.solenoid
    fault = solenoid.fault
    feed.set(
        "solenoid",
        {
            "open": solenoid.is_open,
            "heartbeat_period_s": solenoid.heartbeat_period_s,
            "worst_gap_real_s": solenoid.worst_gap_real_s,
            "fault": None if fault is None else str(fault),
        },
    )
    feed.set(
        "hot",
        {
            "hot_s": monitor.hot_elapsed_s(),
            "hot_run_max_s": safety.hot_run_max_s,
            "flame_lit": monitor.flame_lit,
            "cool_down_s": safety.cool_down_s,
            "cool_down_owed_s": s.cool_down_owed_s,
        },
    )


class SittingSampler:
    """A daemon thread sampling the current sitting every :data:`SAMPLE_PERIOD_S` real seconds."""

    def __init__(self, feed: LiveFeed, session: Callable[[], Session | None]) -> None:
        self.feed = feed
        self.session = session
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="live-sampler", daemon=True)

    def start(self) -> SittingSampler:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.wait(SAMPLE_PERIOD_S):
            s = self.session()
            if s is None:
                continue
            try:
                sample_sitting(self.feed, s)
            except Exception as exc:  # the view is a convenience: it never stops the rig
                log.warning("live view: sampling the sitting failed: %s", exc)


def finite_or_none(value: float) -> float | None:
    """JSON-ready: NaN and infinities are None."""
    return float(value) if math.isfinite(value) else None
