"""Simulation glue: the in-process annulus acoustics behind the two tuning Protocols.

:class:`SimForcingOutput` stands where the TGA1244 driver stands (it keeps each channel's setting and
feeds :meth:`sim.annulus.AnnulusAcoustics.set_drive`); :class:`SimPressureRecorder` stands where the
DAQ and its Kulite conversion stand (it samples the simulated bridge voltages on the injected clock and
converts them with the configured chain). They let the tuning's tests and benchmark sweep many
targets and seeds on a :class:`~foundation.clock.ManualClock` without the wire-level devices;
``ctc tune-forcing`` (``--sim`` included) uses the TGA1244 driver and the DAQ on the served rig.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import hilbert

from foundation.clock import Clock
from foundation.config.pressure import Sensor
from foundation.config.rig import RigConfig
from foundation.errors import CtcError
from sim.annulus import AnnulusAcoustics


class SimForcingLimitError(CtcError):
    """A setting outside the configured generator limits was asked of the simulated output."""


@dataclass
class _Channel:
    freq_hz: float = 1000.0
    amplitude_vpp: float = 0.0
    phase_deg: float = 0.0
    output: bool = False


class SimForcingOutput:
    """A four-channel generator whose outputs drive the simulated speakers (``ForcingOutput``)."""

    def __init__(
        self,
        acoustics: AnnulusAcoustics,
        max_amplitude_vpp: float,
        freq_range_hz: tuple[float, float] = (10.0, 5000.0),
    ) -> None:
        self.acoustics = acoustics
        self.max_amplitude_vpp = float(max_amplitude_vpp)
        self.freq_range_hz = freq_range_hz
        self._channels = {c: _Channel() for c in range(1, 5)}

    def set_channel(
        self,
        channel: int,
        *,
        freq_hz: float | None = None,
        amplitude_vpp: float | None = None,
        phase_deg: float | None = None,
        output: bool | None = None,
    ) -> None:
        if channel not in self._channels:
            raise SimForcingLimitError(f"channel = {channel!r}: allowed 1-4")
        if amplitude_vpp is not None and not 0.0 <= amplitude_vpp <= self.max_amplitude_vpp:
            raise SimForcingLimitError(
                f"amplitude_vpp = {amplitude_vpp!r} on channel {channel}: "
                f"allowed 0..{self.max_amplitude_vpp:g} Vpp"
            )
        low, high = self.freq_range_hz
        if freq_hz is not None and not low <= freq_hz <= high:
            raise SimForcingLimitError(
                f"freq_hz = {freq_hz!r} on channel {channel}: allowed {low:g}..{high:g} Hz"
            )
        state = self._channels[channel]
        if freq_hz is not None:
            state.freq_hz = float(freq_hz)
        if amplitude_vpp is not None:
            state.amplitude_vpp = float(amplitude_vpp)
        if phase_deg is not None:
            state.phase_deg = float(phase_deg)
        if output is not None:
            state.output = bool(output)
        self._push(channel)

    def outputs_off(self) -> None:
        for channel, state in self._channels.items():
            state.output = False
            self._push(channel)

    def _push(self, channel: int) -> None:
        s = self._channels[channel]
        self.acoustics.set_drive(
            channel, amplitude_vpp=s.amplitude_vpp, phase_deg=s.phase_deg, freq_hz=s.freq_hz, on=s.output
        )


class SimPressureRecorder:
    """Samples the simulated sensors in simulated time and converts volts to pascals (``PressureRecorder``).

    The conversion is the Kulite chain of the configuration, ``p = (v - zero) / (gain * sensitivity)``,
    then each sensor's ``gain_correction`` and ``phase_correction_deg`` (a phase added to the
    signal, applied to its analytic signal; exact for the single-frequency mode).
    """

    def __init__(
        self, acoustics: AnnulusAcoustics, clock: Clock, sample_rate_hz: float, sensors: Sequence[Sensor]
    ) -> None:
        self.acoustics = acoustics
        self.clock = clock
        self.sample_rate_hz = float(sample_rate_hz)
        self.sensors = tuple(sensors)

    @property
    def sensor_angles_deg(self) -> list[float]:
        return [s.azimuth_deg for s in self.sensors]

    def record(self, duration_s: float) -> tuple[np.ndarray, float]:
        n = max(1, int(round(duration_s * self.sample_rate_hz)))
        t = self.clock.now() + np.arange(n) / self.sample_rate_hz
        volts = self.acoustics.volts(t)
        self.clock.sleep(n / self.sample_rate_hz)
        scale = np.array([s.amplifier_gain * s.sensitivity_mv_per_pa * 1e-3 for s in self.sensors])
        zero = np.array([s.zero_v for s in self.sensors])
        pressure = (volts - zero) / scale * np.array([s.gain_correction for s in self.sensors])
        phase = np.deg2rad([s.phase_correction_deg for s in self.sensors])
        if np.any(phase != 0):
            mean = pressure.mean(axis=0)
            pressure = mean + np.real(hilbert(pressure - mean, axis=0) * np.exp(1j * phase))
        return pressure, self.sample_rate_hz


@dataclass(frozen=True)
class SimForcingRig:
    """The in-process simulated annulus with its generator and recorder."""

    acoustics: AnnulusAcoustics
    output: SimForcingOutput
    recorder: SimPressureRecorder

    @classmethod
    def from_rig(cls, rig: RigConfig, clock: Clock, sample_rate_hz: float | None = None) -> SimForcingRig:
        """Build from a rig config (limits from ``fgen.limits``, sample rate from ``daq``)."""
        acoustics = AnnulusAcoustics.from_rig(rig)
        limits = rig.fgen.limits
        output = SimForcingOutput(
            acoustics, limits.max_amplitude_vpp, (limits.min_freq_hz, limits.max_freq_hz)
        )
        rate = sample_rate_hz if sample_rate_hz is not None else rig.daq.sample_rate_hz
        return cls(acoustics, output, SimPressureRecorder(acoustics, clock, rate, rig.sensors))
