"""Volts to pascals for the configured Kulite sensors, with the per-sensor corrections.

For each sensor of the rig's ``sensors`` list: the chain formula of :mod:`foundation.kulite` (sensitivity,
zero, amplifier gain), then ``gain_correction`` (multiplies the pressure) and
``phase_correction_deg`` (added to the sensor's phase).

The phase correction is applied in the analytic signal: ``p' = Re{H(p - mean) e^{i phi}} + mean``
with ``H`` the FFT Hilbert transform (:func:`scipy.signal.hilbert`). That adds ``phi`` to the phase of
every frequency component (a sensor whose phase is ``phi`` behind reads correctly again), which for the
narrow-band forcing is the same as the thesis's correction at the forcing frequency. The mean (DC) is
left alone, having no phase. Like any FFT method it is exact for records holding whole periods and
slightly wrong within a few periods of a record's ends.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from foundation.config.pressure import Sensor
from foundation.errors import ConfigError
from foundation.kulite import pressure_from_volts


def sensor_pressure_pa(sensor: Sensor, volts: np.ndarray) -> np.ndarray:
    """Corrected pascals of one sensor from its channel's volts (1-D, samples)."""
    pressure = (
        pressure_from_volts(
            volts,
            zero_v=sensor.zero_v,
            amplifier_gain=sensor.amplifier_gain,
            sensitivity_mv_per_pa=sensor.sensitivity_mv_per_pa,
        )
        * sensor.gain_correction
    )
    if sensor.phase_correction_deg:
        from scipy.signal import hilbert  # (imported here: scipy.signal takes seconds to import)

        mean = pressure.mean()
        analytic = hilbert(pressure - mean)
        pressure = np.real(analytic * np.exp(1j * np.deg2rad(sensor.phase_correction_deg))) + mean
    return pressure


class KuliteChain:
    """The configured sensors, in config order; converts DAQ reads into pressures."""

    def __init__(self, sensors: Sequence[Sensor]) -> None:
        if not sensors:
            raise ConfigError("sensors: at least one pressure sensor is needed")
        self.sensors = tuple(sensors)
        if any(s.phase_correction_deg for s in self.sensors):
            import scipy.signal  # noqa: F401  (now, not in the middle of a recording)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sensors)

    @property
    def channels(self) -> tuple[str, ...]:
        """DAQ channels of the sensors, in sensor order."""
        return tuple(s.channel for s in self.sensors)

    @property
    def azimuths_deg(self) -> np.ndarray:
        return np.array([s.azimuth_deg for s in self.sensors], dtype=np.float64)

    def pressures_pa(self, volts: np.ndarray, channels: Sequence[str]) -> np.ndarray:
        """Pressures shaped ``(samples, sensors)`` (the layout of ``analyse_mode``) from a DAQ read.

        ``volts`` is ``(channels, samples)`` with rows named by ``channels``; channels that carry no
        sensor (the camera's exposure pulse) are ignored.
        """
        volts = np.asarray(volts, dtype=np.float64)
        if volts.ndim != 2 or volts.shape[0] != len(channels):
            raise ValueError(f"volts shape {volts.shape} does not match {len(channels)} channels")
        rows = {name: i for i, name in enumerate(channels)}
        missing = [s.channel for s in self.sensors if s.channel not in rows]
        if missing:
            raise ConfigError(f"sensors: channels {missing} are not in the DAQ read {list(channels)}")
        return np.stack([sensor_pressure_pa(s, volts[rows[s.channel]]) for s in self.sensors], axis=1)
