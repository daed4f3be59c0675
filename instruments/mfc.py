"""The reading every mass flow controller driver returns, and flow-unit conversions.

The interface the drivers offer is :class:`instruments.protocols.MFC`: procedures and interlocks use
only it, so a serial Alicat, a Modbus Alicat (or any other controller with its methods) fit the same code.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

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
