"""Pressure sections: ``daq`` and ``sensors`` (Kulite chain, ``p = (v - zero) / (gain * sensitivity)``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, PositiveFloat, model_validator

from foundation.config.base import Section

BASE_RATE_HZ = 51200.0
"""NI 9234-class base rate; the allowed rates are this divided by 1..31."""

SLOWEST_RATE_HZ = BASE_RATE_HZ / 31
"""The slowest rate of an NI 9234-class module (about 1651.6 S/s)."""


class Daq(Section):
    """The dynamic signal acquisition device recording pressures and the camera's exposure pulses."""

    backend: Literal["sim", "nidaqmx"] = "sim"
    device: str = "Dev1"
    endpoint: str = Field(
        "sim://daq", description="backend 'sim': simulator link 'host:port' (sim://daq: started in-process)"
    )
    sample_rate_hz: PositiveFloat = Field(BASE_RATE_HZ, description="requested rate; the device coerces it")
    range_v: PositiveFloat = Field(5.0, description="input range +-V")
    exposure_channel: str = Field("ai3", description="channel wired to the camera's exposure output")
    start_trigger: str = Field("/Dev1/PFI0", description="digital start-trigger line")
    filter_delay_samples: float = Field(
        38.4,
        ge=0.0,
        description="delta-sigma filter delay, samples (read back from the device when possible)",
    )

    @model_validator(mode="after")
    def _rate(self) -> Daq:
        divisor = BASE_RATE_HZ / self.sample_rate_hz
        if not 1 <= round(divisor) <= 31:
            raise ValueError(
                f"sample_rate_hz = {self.sample_rate_hz} is outside {SLOWEST_RATE_HZ:.1f}..{BASE_RATE_HZ:.0f}"
            )
        return self


class Sensor(Section):
    """One Kulite pressure sensor and its bridge-amplifier channel."""

    name: str = Field(pattern=r"^[A-Za-z][A-Za-z0-9_]*$")
    channel: str = Field(description="DAQ channel, e.g. ai0")
    azimuth_deg: float = Field(ge=-360.0, le=360.0)
    axial_position_mm: float = Field(-45.0, description="Y of the sensor; negative is below the dump plane")
    sensitivity_mv_per_pa: PositiveFloat = 4.2857e-3
    amplifier_gain: PositiveFloat = 1000.0
    zero_v: float = 0.0
    gain_correction: PositiveFloat = Field(1.0, description="multiplies the pressure (post-calibration fix)")
    phase_correction_deg: float = Field(0.0, ge=-180.0, le=180.0, description="added to the sensor's phase")


def _default_sensors() -> list[Sensor]:
    return [
        Sensor(name=f"P{i + 1}", channel=f"ai{i}", azimuth_deg=az) for i, az in enumerate((0.0, 120.0, 240.0))
    ]


def check_sensor_names(sensors: list[Sensor]) -> None:
    """Sensor names and channels must be unique."""
    names = [s.name for s in sensors]
    if len(set(names)) != len(names):
        raise ValueError(f"sensor names repeat: {names}")
    channels = [s.channel for s in sensors]
    if len(set(channels)) != len(channels):
        raise ValueError(f"sensor channels repeat: {channels}")
