"""Flow sections: ``gases``, ``mfc``, ``solenoid``, ``reference_conditions`` and ``safety``."""

from __future__ import annotations

import math
import os
from typing import Literal

from pydantic import Field, NonNegativeFloat, PositiveFloat, PositiveInt, field_validator, model_validator

from foundation.config.base import Section
from foundation.gases import STOICH_O2_PER_FUEL, canonical_gas_name


def _gas(value: str) -> str:
    return canonical_gas_name(value)


class Gases(Section):
    """Which gases burn: the fuel and the oxidiser (air)."""

    fuel: str = "C2H4"
    oxidiser: str = "Air"

    @field_validator("fuel", "oxidiser")
    @classmethod
    def _known(cls, value: str) -> str:
        return _gas(value)

    @field_validator("fuel")
    @classmethod
    def _burnable(cls, value: str) -> str:
        if value not in STOICH_O2_PER_FUEL:
            raise ValueError(f"{value!r} is not a fuel; allowed: {', '.join(STOICH_O2_PER_FUEL)}")
        return value


class MFCUnit(Section):
    """One Alicat mass flow controller (or meter)."""

    role: Literal["air", "fuel"] = Field(description="what this unit meters")
    transport: Literal["serial", "modbus_tcp", "modbus_rtu"] = "serial"
    port: str | None = Field(None, description="serial device, e.g. /dev/ttyUSB0 (serial, modbus_rtu)")
    unit_id: str = Field("A", pattern="^[A-Z]$", description="ASCII unit ID on the bus, A-Z")
    baud: Literal[2400, 9600, 19200, 38400, 57600, 115200] = 19200
    host: str | None = Field(None, description="Modbus TCP host")
    tcp_port: int = Field(502, ge=1, le=65535, description="Modbus TCP port (502 assumed, unconfirmed)")
    device_id: int = Field(1, ge=1, le=247, description="Modbus device (slave) ID")
    full_scale_slpm: PositiveFloat
    gas: str
    controller: bool = Field(True, description="false for a meter (no setpoint)")
    firmware: str = Field("auto", description="'auto' to read VE, or a version such as '10v20' or '5v12'")
    stream: bool = False

    @field_validator("gas")
    @classmethod
    def _known(cls, value: str) -> str:
        return _gas(value)

    @property
    def bus(self) -> str:
        """The bus this unit shares with others: its serial port (as a normalised path) or its Modbus
        TCP endpoint. Units on one bus need distinct addresses and fail together when it fails."""
        if self.transport == "modbus_tcp":
            return f"{self.host}:{self.tcp_port}"
        port = str(self.port)
        return port if port.startswith("sim://") else os.path.normpath(port)

    @property
    def address(self) -> str:
        """The unit's address on its bus: the ASCII unit ID, or the Modbus device ID."""
        return self.unit_id if self.transport == "serial" else str(self.device_id)

    @model_validator(mode="after")
    def _endpoint(self) -> MFCUnit:
        if self.transport in ("serial", "modbus_rtu") and not self.port:
            raise ValueError(f"transport = {self.transport!r} needs a port")
        if self.transport == "modbus_tcp" and not self.host:
            raise ValueError("transport = 'modbus_tcp' needs a host")
        return self


class Solenoid(Section):
    """Normally closed fuel shut-off valve behind a relay with a heartbeat (watchdog) input."""

    backend: Literal["sim", "nidaqmx"] = "sim"
    line: str = Field("Dev1/port0/line0", description="digital output line driving the heartbeat")
    heartbeat_period_s: PositiveFloat = Field(
        0.1, description="period of the heartbeat square wave, real seconds (also on a simulated rig)"
    )
    watchdog_timeout_s: PositiveFloat = Field(
        1.5,
        description="relay drops out after this long without heartbeat, real seconds also on a simulated "
        "rig (at most 5 s; at least the heartbeat period plus the measured jitter margin: docs/safety.md)",
    )

    @model_validator(mode="after")
    def _period(self) -> Solenoid:
        if self.heartbeat_period_s >= self.watchdog_timeout_s:
            raise ValueError(
                f"heartbeat_period_s = {self.heartbeat_period_s} must be shorter than "
                f"watchdog_timeout_s = {self.watchdog_timeout_s}"
            )
        return self


class ReferenceConditions(Section):
    """Standard conditions of the MFCs' standard litres (Alicat default 25 C, 14.696 psia)."""

    temperature_c: float = Field(25.0, ge=-50.0, le=100.0)
    pressure_psia: PositiveFloat = 14.696


class Safety(Section):
    """Limits the procedures and interlocks enforce. Every key is required: no safety value is ever
    defaulted silently; each is held below its ceiling (``docs/safety.md``, ``ctc rig check``)."""

    phi_min: PositiveFloat = Field(description="lowest equivalence ratio allowed")
    phi_max: PositiveFloat = Field(description="highest equivalence ratio allowed")
    flashback_min_velocity_m_s: PositiveFloat = Field(
        description="bulk velocity below which flashback is a risk"
    )
    hot_run_max_s: PositiveFloat = Field(description="longest flame time between cool-down breaks, s")
    cool_down_s: NonNegativeFloat = Field(description="cool-down break with air on after a hot run, s")
    ignition_timeout_s: PositiveFloat = Field(
        description="fuel open without a confirmed flame for longer trips, s"
    )
    purge_air_slpm: PositiveFloat = Field(description="air kept on after a stop to purge and cool")
    flow_tolerance_fraction: PositiveFloat = Field(description="allowed |reading - setpoint| / setpoint")
    flow_deviation_delay_s: PositiveFloat = Field(description="how long a flow may be off its setpoint, s")
    max_failed_polls: PositiveInt = Field(
        description="failed or late polls of one MFC (or failed rounds of one bus) within the last "
        "comm_window_polls that trip the communication interlock"
    )
    comm_window_polls: PositiveInt = Field(
        description="length of the communication interlock's sliding window"
    )
    late_reply_s: PositiveFloat = Field(
        description="a poll answered later than this (real seconds) counts as failed: a late reply is stale"
    )
    max_pressure_amplitude_pa: PositiveFloat = Field(
        description="largest excursion of any sensor from its mean before the pressure interlock trips, Pa"
    )

    def pressure_target_problem(self, key: str, amplitude_pa: float) -> str | None:
        """Why ``amplitude_pa`` cannot be a forcing target (None when it can): the pressure interlock
        trips above ``max_pressure_amplitude_pa``, so a target beyond it asks for an emergency stop."""
        limit = self.max_pressure_amplitude_pa
        if math.isfinite(amplitude_pa) and 0.0 < amplitude_pa <= limit:
            return None
        return (
            f"{key} = {amplitude_pa:g}: allowed 0..{limit:g} Pa (above it the pressure interlock trips: "
            "safety.max_pressure_amplitude_pa)"
        )

    @model_validator(mode="after")
    def _band(self) -> Safety:
        if self.phi_min >= self.phi_max:
            raise ValueError(f"phi_min = {self.phi_min} must be below phi_max = {self.phi_max}")
        if self.max_failed_polls > self.comm_window_polls:
            raise ValueError(
                f"max_failed_polls = {self.max_failed_polls} must not exceed comm_window_polls = "
                f"{self.comm_window_polls}"
            )
        return self
