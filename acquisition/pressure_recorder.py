"""Pressures recorded on demand (no trigger) through the Kulite chain: what forcing tuning measures.

:class:`DaqPressureRecorder` fits the tuner's ``PressureRecorder`` protocol (``sensor_angles_deg``,
``record(duration_s) -> (pressure_pa (samples, sensors), sample_rate_hz)``). Each record's amplitude
also goes to ``on_amplitude`` (the pressure interlock), so a tuning that overdrives the drivers trips
like a recording would.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from ctc.config import RigConfig
from ctc.kulite import pressure_from_volts
from instruments.daq.base import PressureDaq


class DaqPressureRecorder:
    """Record the rig's pressure sensors now, in pascals."""

    def __init__(
        self,
        rig: RigConfig,
        daq: PressureDaq,
        sensors: Sequence[str] | None = None,
        *,
        sample_rate_hz: float | None = None,
        on_amplitude: Callable[[float], None] | None = None,
    ) -> None:
        names = list(sensors) if sensors is not None else [s.name for s in rig.sensors]
        by_name = {s.name: s for s in rig.sensors}
        self.sensors = [by_name[name] for name in names]
        self.rig = rig
        self.daq = daq
        self.sample_rate_hz = sample_rate_hz or rig.daq.sample_rate_hz
        self.on_amplitude = on_amplitude

    @property
    def sensor_angles_deg(self) -> list[float]:
        return [s.azimuth_deg for s in self.sensors]

    def record(self, duration_s: float) -> tuple[np.ndarray, float]:
        channels = [s.channel for s in self.sensors]
        n = max(2, math.ceil(duration_s * self.sample_rate_hz))
        timing = self.daq.configure(
            channels, self.sample_rate_hz, samples_per_channel=n, range_v=self.rig.daq.range_v
        )
        n = max(2, math.ceil(duration_s * timing.sample_rate_hz))
        if n != timing.samples_per_channel:
            timing = self.daq.configure(
                channels, timing.sample_rate_hz, samples_per_channel=n, range_v=self.rig.daq.range_v
            )
        self.daq.start()
        try:
            volts = self.daq.read(n, timeout_s=10.0 + duration_s)
        finally:
            self.daq.stop()
        pressure = np.stack(
            [
                pressure_from_volts(
                    volts[i],
                    zero_v=s.zero_v,
                    amplifier_gain=s.amplifier_gain,
                    sensitivity_mv_per_pa=s.sensitivity_mv_per_pa,
                )
                * s.gain_correction
                for i, s in enumerate(self.sensors)
            ],
            axis=1,
        )
        if self.on_amplitude is not None and pressure.size:
            self.on_amplitude(float(np.max(np.abs(pressure - pressure.mean(axis=0)))))
        return pressure, timing.sample_rate_hz
