"""The mass flow controller interface every MFC driver offers, and its reading.

Procedures and interlocks use only this interface, so a serial Alicat, a Modbus Alicat (or any other
controller with these methods) fit the same code (a structural Protocol, as in Bluesky's protocols).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

FLOW_UNIT_TO_SLPM = {"SLPM": 1.0, "SCCM": 1e-3, "SL/M": 1.0, "SCCS": 60e-3, "SLPH": 1.0 / 60.0}
"""Factors from mass-flow units to standard litres per minute."""


def to_slpm(value: float, units: str) -> float:
    """``value`` in ``units`` as SLPM; ``ValueError`` for a unit without a factor."""
    try:
        return value * FLOW_UNIT_TO_SLPM[units.upper()]
    except KeyError:
        raise ValueError(f"mass-flow unit {units!r} is not one of {', '.join(FLOW_UNIT_TO_SLPM)}") from None


@dataclass(frozen=True)
class MFCReading:
    """One poll of an MFC, in the unit's engineering units (``units`` names them per quantity)."""

    unit: str
    pressure: float
    temperature: float
    volumetric_flow: float
    mass_flow: float
    setpoint: float | None
    gas: str
    status: frozenset[str]
    totalizer: float | None = None
    units: Mapping[str, str] = field(default_factory=dict)

    @property
    def mass_flow_slpm(self) -> float:
        """The mass flow in standard litres per minute."""
        return to_slpm(self.mass_flow, self.units.get("mass_flow", "SLPM"))

    @property
    def setpoint_slpm(self) -> float | None:
        """The setpoint in standard litres per minute (None for a meter)."""
        if self.setpoint is None:
            return None
        return to_slpm(self.setpoint, self.units.get("setpoint", self.units.get("mass_flow", "SLPM")))

    def as_dict(self) -> dict:
        """Plain JSON-ready form (status as a sorted list)."""
        return {
            "unit": self.unit,
            "pressure": self.pressure,
            "temperature": self.temperature,
            "volumetric_flow": self.volumetric_flow,
            "mass_flow": self.mass_flow,
            "setpoint": self.setpoint,
            "gas": self.gas,
            "status": sorted(self.status),
            "totalizer": self.totalizer,
            "units": dict(self.units),
        }


@runtime_checkable
class MFC(Protocol):
    """A mass flow controller (or meter: setpoint methods raise)."""

    name: str
    full_scale_slpm: float | None

    @property
    def firmware(self) -> str:
        """Firmware version as the unit reports it (e.g. ``'10v20'``)."""
        ...

    @property
    def units(self) -> Mapping[str, str]:
        """Unit of each quantity of :class:`MFCReading` (``pressure``, ``mass_flow``, ...)."""
        ...

    def read(self) -> MFCReading:
        """Poll the unit."""
        ...

    def set_flow_slpm(self, flow_slpm: float) -> None:
        """Set the mass-flow setpoint (SLPM), verified against the unit's reply."""
        ...

    def set_gas(self, gas: str | int) -> None:
        """Select the gas by short name (``'C2H4'``) or Alicat index."""
        ...

    def tare(self) -> None:
        """Zero the flow reading (only with no gas flowing)."""
        ...

    def hold(self) -> None:
        """Hold the valve at its present position."""
        ...

    def close_valve(self) -> None:
        """Hold the valve closed."""
        ...

    def cancel_hold(self) -> None:
        """Return to closed-loop control of the setpoint."""
        ...

    def close(self) -> None:
        """Release the link."""
        ...
