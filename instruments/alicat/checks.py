"""Checks both Alicat drivers (ASCII and Modbus) make before sending a command."""

from __future__ import annotations

from foundation.gases import ALICAT_GAS_BY_INDEX, gas_index
from instruments.alicat.errors import AlicatRefusedError
from instruments.mfc import MFCReading

TARE_MAX_FRACTION = 0.01
"""A flow tare is refused while the unit reads more than this share of full scale."""


def check_setpoint(flow_slpm: float, full_scale_slpm: float | None, unit: str, command: str = "") -> None:
    """Refuse a setpoint below zero, not a number, or above the full scale (when known)."""
    if not (flow_slpm >= 0 and (full_scale_slpm is None or flow_slpm <= full_scale_slpm)):
        allowed = f"0..{full_scale_slpm:g}" if full_scale_slpm is not None else ">= 0"
        raise AlicatRefusedError(f"setpoint {flow_slpm!r} SLPM outside {allowed} SLPM", unit, command)


def gas_number(gas: str | int, unit: str, command: str = "") -> int:
    """Alicat gas index of a short name (``'C2H4'``), a digit string or an index; refused if unknown."""
    try:
        index = gas if isinstance(gas, int) else int(gas) if str(gas).isdigit() else gas_index(str(gas))
    except ValueError as exc:
        raise AlicatRefusedError(str(exc), unit, command) from None
    if index not in ALICAT_GAS_BY_INDEX:
        raise AlicatRefusedError(f"gas index {index}: allowed 0..{max(ALICAT_GAS_BY_INDEX)}", unit, command)
    return index


def check_tare(reading: MFCReading, full_scale_slpm: float | None, unit: str, command: str = "") -> None:
    """Refuse a flow tare unless the unit reads (almost) no flow: a tare with gas flowing zeroes wrongly."""
    limit = TARE_MAX_FRACTION * (full_scale_slpm or 0.0)
    if abs(reading.mass_flow_slpm) > limit:
        raise AlicatRefusedError(
            f"tare needs zero flow; reading {reading.mass_flow_slpm:.3g} SLPM "
            f"(allowed |flow| <= {limit:.3g} SLPM)",
            unit,
            command,
        )
