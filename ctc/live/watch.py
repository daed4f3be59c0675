"""Watching a rig nothing else drives (``ctc monitor``): its MFCs, solenoid and pressures on the live feed.

This process owns the devices (serial ports are exclusive), so it polls them itself: every MFC each
period, the pressures every :data:`PRESSURE_EVERY` periods. No setpoint is ever sent: the interlocks are
shown disarmed, since nothing here can let fuel flow.
"""

from __future__ import annotations

import threading

from acquisition.devices import RigDevices
from acquisition.interlocks import RULES
from acquisition.live import poll_flows, publish_pressure
from acquisition.pressure_recorder import DaqPressureRecorder
from foundation.clock import Clock
from foundation.config import RigConfig
from foundation.live_feed import LiveFeed
from instruments.kulite import KuliteChain

PRESSURE_EVERY = 4
"""Periods between two pressure records."""
PRESSURE_RECORD_S = 0.1


def watch_rig(
    rig: RigConfig,
    devices: RigDevices,
    feed: LiveFeed,
    clock: Clock,
    stop: threading.Event,
    period_s: float = 0.5,
) -> None:
    """Publish the rig's state every ``period_s`` clock seconds until ``stop`` is set."""
    recorder = None
    if devices.daq is not None:
        recorder = DaqPressureRecorder(devices.daq, KuliteChain(rig.sensors), rig.daq.sample_rate_hz,
                                       range_v=rig.daq.range_v)  # fmt: skip
    idle = "not checked (nothing here lets fuel flow)"
    feed.set("interlocks", {"armed": False, "rules": dict.fromkeys(RULES, idle), "trip": None})
    feed.set("step", {"name": f"watching the rig {rig.name} (ctc monitor)", "number": 0})
    round_ = 0
    while not stop.is_set():
        poll_flows(feed, rig, devices.mfcs)
        solenoid = devices.solenoid
        feed.set("solenoid", {"open": solenoid.is_open, "heartbeat_period_s": solenoid.heartbeat_period_s,
                              "worst_gap_real_s": solenoid.worst_gap_real_s, "fault": None})  # fmt: skip
        if recorder is not None and round_ % PRESSURE_EVERY == 0:
            pressure, rate = recorder.record(PRESSURE_RECORD_S)
            publish_pressure(feed, rig, pressure, rate)
        round_ += 1
        clock.sleep(period_s)
