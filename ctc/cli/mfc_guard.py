"""The interlocks of a manual ``ctc mfc`` command: which rig unit the arguments reach, and whether the
change they ask for is safe with what flows now.

A unit is identified by where it really is, not by how it is spelled: the real path of its serial port
(symlinks, ``.`` and ``..`` resolved) with its unit ID, or the addresses its Modbus host resolves to with
the TCP port and device ID. A change is refused when it would break a rule the interlock monitor enforces
during a sitting: fuel without enough air, air cut below what the flowing fuel needs (rich limit and
flashback velocity), or a gas other than the one the rig file gives the unit's role.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable

from acquisition.flows import check_air_for_fuel, minimum_air_slpm
from acquisition.interlocks import FUEL_ON_SLPM_FRACTION
from foundation.config import RigConfig
from foundation.config.flow import MFCUnit
from foundation.errors import ConfigError, SafetyError
from foundation.gases import ALICAT_GAS_BY_INDEX, canonical_gas_name

NOT_CHECKED_WITHOUT_RIG = (
    "--no-rig: NOT checked: which unit this is (its role and full scale), the air needed for fuel, the "
    "flashback margin of flowing fuel, the rig's gases"
)
"""What ``ctc mfc set|gas --no-rig`` tells the operator it does not check."""


def real_port(port: str) -> str:
    """The real path of a serial port (``sim://`` endpoints as they are)."""
    return port if port.startswith("sim://") else os.path.realpath(port)


def host_addresses(host: str) -> set[str]:
    """Every address ``host`` resolves to (just ``host`` when it does not resolve)."""
    try:
        return {info[4][0] for info in socket.getaddrinfo(host, None)} | {host}
    except (OSError, UnicodeError):
        return {host}


def identify_serial(rig: RigConfig, port: str, unit_id: str) -> tuple[str, MFCUnit] | None:
    """The rig's ASCII-serial unit on ``port`` with ``unit_id``, however the port is spelled."""
    where = real_port(port)
    for name, unit in rig.mfc.items():
        if unit.transport == "serial" and unit.unit_id == unit_id and real_port(str(unit.port)) == where:
            return name, unit
    return None


def identify_modbus(rig: RigConfig, host: str, tcp_port: int, device_id: int) -> tuple[str, MFCUnit] | None:
    """The rig's Modbus TCP unit at ``host:tcp_port`` with ``device_id``, whatever name the host is given."""
    addresses = host_addresses(host)
    for name, unit in rig.mfc.items():
        if (
            unit.transport == "modbus_tcp"
            and unit.tcp_port == tcp_port
            and unit.device_id == device_id
            and host_addresses(str(unit.host)) & addresses
        ):
            return name, unit
    return None


def check_setpoint(rig: RigConfig, name: str, value_slpm: float, read_flow: Callable[[str], float]) -> None:
    """:class:`SafetyError` when setting ``name`` to ``value_slpm`` breaks an air-fuel rule.

    ``read_flow(name)`` is the mass flow (SLPM) an MFC of the rig reads now.
    """
    air_names, fuel_names = list(rig.mfc_units("air")), list(rig.mfc_units("fuel"))
    others = {n: read_flow(n) for n in air_names + fuel_names if n != name}
    if rig.mfc[name].role == "fuel":
        air = sum(others[n] for n in air_names)
        check_air_for_fuel(rig, air, value_slpm + sum(others[n] for n in fuel_names if n != name))
        return
    fuel = sum(others[n] for n in fuel_names)
    fuel_on = FUEL_ON_SLPM_FRACTION * sum(rig.mfc[n].full_scale_slpm for n in fuel_names)
    air = value_slpm + sum(others[n] for n in air_names if n != name)
    needed = minimum_air_slpm(rig, fuel)
    if fuel > fuel_on and air < needed:
        raise SafetyError(
            f"air setpoint {value_slpm:g} SLPM for mfc.{name} refused: {fuel:.2f} SLPM of fuel flows, so at "
            f"least {needed:.1f} SLPM of air is needed and the air would be {air:.1f} SLPM (safety.phi_max and "
            "flashback_min_velocity_m_s); set the fuel to zero first"
        )


def check_gas(rig: RigConfig, name: str, gas: str) -> None:
    """:class:`SafetyError` when ``gas`` (a name or an Alicat index) is not the gas of the unit's role."""
    unit = rig.mfc[name]
    wanted = rig.gases.fuel if unit.role == "fuel" else rig.gases.oxidiser
    try:
        given = ALICAT_GAS_BY_INDEX[int(gas)] if gas.strip().isdigit() else canonical_gas_name(gas)
    except (KeyError, ValueError) as exc:
        raise ConfigError(f"gas {gas!r}: {exc}") from None
    if given != wanted:
        raise SafetyError(
            f"gas {gas!r} for mfc.{name} refused: it is the rig's {unit.role} unit, whose gas is {wanted!r} "
            f"(gases.{'fuel' if unit.role == 'fuel' else 'oxidiser'}); a wrong gas table falsifies every flow"
        )
