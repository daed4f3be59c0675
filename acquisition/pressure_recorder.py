"""Pressure records in pascals from the DAQ: the :class:`~acquisition.protocols.PressureRecorder` of a rig.

:class:`DaqPressureRecorder` records the Kulite sensors' channels as one acquisition per record
(configure continuous, start, read the record's samples, stop), at the rate the device coerces the
request to, and converts the volts with the configured chain (:class:`instruments.kulite.KuliteChain`:
sensitivity, zero, amplifier gain, per-sensor gain and phase corrections). It works with any
:class:`instruments.daq.PressureDaq` backend. ``ctc tune-forcing`` and the sequencer's hot tuning use
it; each record's amplitude (:func:`peak_amplitude_pa`) also goes to ``on_amplitude`` (the sequencer's
pressure interlock), so a tuning that overdrives the drivers trips like a recording would.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from instruments.kulite import KuliteChain
from instruments.protocols import PressureDaq

log = logging.getLogger(__name__)

READ_MARGIN_S = 10.0
"""Real seconds a read may take beyond the record's own length (wire timeouts stay real)."""


def peak_amplitude_pa(pressure_pa: np.ndarray) -> float:
    """The largest excursion of any sensor from its mean, Pa (``pressure_pa`` is (samples, sensors))."""
    if pressure_pa.size == 0:
        return 0.0
    return float(np.max(np.abs(pressure_pa - pressure_pa.mean(axis=0))))


class DaqPressureRecorder:
    """Records ``chain``'s sensors on ``daq``; ``record(duration_s) -> (pressure_pa (samples, sensors), rate)``."""

    def __init__(
        self,
        daq: PressureDaq,
        chain: KuliteChain,
        sample_rate_hz: float,
        *,
        range_v: float = 5.0,
        on_amplitude: Callable[[float], None] | None = None,
        on_pressure: Callable[[np.ndarray], None] | None = None,
    ) -> None:
        self.daq = daq
        self.chain = chain
        self.sample_rate_hz = float(sample_rate_hz)
        self.range_v = float(range_v)
        self.on_amplitude = on_amplitude
        self.on_pressure = on_pressure
        """Called with each record ``(samples, sensors)`` Pa (the interlocks: amplitude and flame noise)."""

    @property
    def sensor_angles_deg(self) -> list[float]:
        return [float(a) for a in self.chain.azimuths_deg]

    def record(self, duration_s: float) -> tuple[np.ndarray, float]:
        """Record ``duration_s`` seconds from now, at the device's actual rate."""
        channels = self.chain.channels
        # continuous, so that the record is sized by the rate the device actually took
        timing = self.daq.configure(
            channels, self.sample_rate_hz, samples_per_channel=None, range_v=self.range_v
        )
        n = max(2, int(round(duration_s * timing.sample_rate_hz)))
        self.daq.start()
        try:
            volts = self.daq.read(n, timeout_s=duration_s + READ_MARGIN_S)
        finally:
            self.daq.stop()
        log.debug("recorded %d samples of %s at %.1f Hz", n, list(channels), timing.sample_rate_hz)
        pressure = self.chain.pressures_pa(volts, channels)
        if self.on_amplitude is not None:
            self.on_amplitude(peak_amplitude_pa(pressure))
        if self.on_pressure is not None:
            self.on_pressure(pressure)
        return pressure, timing.sample_rate_hz
