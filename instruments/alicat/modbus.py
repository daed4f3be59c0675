"""The same MFC interface over Modbus RTU or TCP (Alicat units ordered with Modbus).

Register map of Alicat's Modbus RTU manual, 2017 edition (:data:`MAP_EDITION`; register numbers are
1-based, the PDU address is one less; see ``docs/protocols.md``): 1000/1001 command ID / argument
(written together with FC16; 1001 then reads back the result), 1010-1011 setpoint (**write-only**),
1200 gas number, 1201-1202 status bits, 1203-1210 pressure, temperature, volumetric and mass flow,
1211-1212 the mass-flow setpoint a controller is running (read-only: the setpoint is read back here).
Floats are IEEE-754 over two registers, big-endian, high word first. This map carries no units and no
firmware version: units come from the rig config.

The constructor connects and reads the gas register once (the unit answers at this device ID); no
setpoint or data is read until :meth:`AlicatModbusMFC.read`.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

from pymodbus.client import ModbusTcpClient
from pymodbus.client.mixin import ModbusClientMixin
from pymodbus.exceptions import ModbusException

from foundation.gases import ALICAT_GAS_BY_INDEX
from instruments.alicat.checks import check_setpoint, check_tare, gas_number
from instruments.alicat.errors import (
    AlicatError,
    AlicatRejectedError,
    AlicatTimeoutError,
    AlicatUnsupportedError,
)
from instruments.mfc import FLOW_UNIT_TO_SLPM, MFCReading

log = logging.getLogger(__name__)

MAP_EDITION = "Alicat Modbus RTU manual, 2017 edition"
"""The register map this driver speaks; every register error names it."""

REG_COMMAND = 1000
REG_SETPOINT = 1010
"""Setpoint to write (write-only in the 2017 map: never read)."""
REG_GAS = 1200
"""Start of the block 1200-1210: gas, status (2), pressure, temperature, volumetric, mass flow (2 each)."""
REG_SETPOINT_STATISTIC = 1211
"""The mass-flow setpoint in force (1211-1212, read-only), right after the data block."""
DATA_REGISTERS = REG_SETPOINT_STATISTIC - REG_GAS
"""Registers of a meter's data block (1200-1210); a controller's adds the setpoint (1200-1212)."""

COMMAND_GAS = 1
COMMAND_TARE = 4
TARE_FLOW = 2
COMMAND_VALVE = 6
VALVE_CANCEL, VALVE_HOLD_CLOSED, VALVE_HOLD_CURRENT = 0, 1, 2

RESULTS = {32769: "invalid command", 32770: "invalid setting", 32771: "unsupported"}

STATUS_BITS = ("TOV", "TOV", "VOV", "VOV", "MOV", "MOV", "POV", "OVR", "HLD", "ADC", "EXH", "OPL", "TMF")
"""Status code of each bit of registers 1201-1202 (bit 0 first; over- and under-range share a code)."""

MODBUS_UNITS = {
    "pressure": "PSIA",
    "temperature": "C",
    "volumetric_flow": "LPM",
    "mass_flow": "SLPM",
    "setpoint": "SLPM",
}

_F32 = ModbusClientMixin.DATATYPE.FLOAT32


class AlicatModbusMFC:
    """An Alicat unit on a pymodbus client (``ModbusTcpClient`` or ``ModbusSerialClient``)."""

    def __init__(
        self,
        client: Any,
        device_id: int = 1,
        *,
        name: str | None = None,
        controller: bool = True,
        full_scale_slpm: float | None = None,
        units: Mapping[str, str] | None = None,
        owns_client: bool = True,
    ) -> None:
        self.client = client
        self.device_id = device_id
        self.name = name or f"modbus:{device_id}"
        self.controller = controller
        self.full_scale_slpm = full_scale_slpm
        self._units = dict(MODBUS_UNITS, **(units or {}))
        self._owns_client = owns_client
        if not client.connected and not client.connect():
            raise AlicatTimeoutError(
                f"cannot connect to the Modbus endpoint of device {device_id}", self.name
            )
        self.gas_number = self._read(REG_GAS, 1, "gas")[0]
        """The gas register as the unit answered when it was opened (its identification)."""

    @classmethod
    def tcp(cls, host: str, port: int = 502, device_id: int = 1, timeout_s: float = 1.0, **kwargs: Any):
        """Connect over Modbus TCP (port 502 assumed by default, unconfirmed)."""
        return cls(ModbusTcpClient(host, port=port, timeout=timeout_s, retries=1), device_id, **kwargs)

    @property
    def firmware(self) -> str:
        return "modbus"

    @property
    def units(self) -> Mapping[str, str]:
        return dict(self._units)

    def identity(self) -> dict[str, object]:
        """What the unit told about itself when opened (this map has no model or firmware register)."""
        return {
            "transport": "modbus",
            "device_id": self.device_id,
            "register_map": MAP_EDITION,
            "gas_register": self.gas_number,
        }

    # --- registers ----------------------------------------------------------------------------
    def _where(self, register: int, count: int) -> str:
        last = register + count - 1
        span = f"register {register}" if count == 1 else f"registers {register}-{last}"
        return f"{span}, {MAP_EDITION}"

    def _read(self, register: int, count: int, what: str) -> list[int]:
        where = self._where(register, count)
        try:
            reply = self.client.read_holding_registers(register - 1, count=count, device_id=self.device_id)
        except ModbusException as exc:
            raise AlicatTimeoutError(f"reading {what} ({where}): {exc}", self.name) from None
        if reply.isError():
            raise AlicatRejectedError(f"reading {what} ({where}): {reply}", self.name)
        return list(reply.registers)

    def _write(self, register: int, values: list[int], what: str) -> None:
        where = self._where(register, len(values))
        try:
            reply = self.client.write_registers(register - 1, values, device_id=self.device_id)
        except ModbusException as exc:
            raise AlicatTimeoutError(f"writing {what} ({where}): {exc}", self.name) from None
        if reply.isError():
            raise AlicatRejectedError(f"writing {what} ({where}): {reply}", self.name)

    def _command(self, command: int, argument: int, what: str) -> None:
        self._write(REG_COMMAND, [command, argument], what)
        result = self._read(REG_COMMAND + 1, 1, what)[0]
        if result != 0:
            raise AlicatRejectedError(
                f"{what}: {RESULTS.get(result, f'result {result}')}", self.name, str(command)
            )

    # --- the MFC interface --------------------------------------------------------------------
    def read(self) -> MFCReading:
        count = DATA_REGISTERS + 2 if self.controller else DATA_REGISTERS
        block = self._read(REG_GAS, count, "data")
        status_word = (block[1] << 16) | block[2]
        status = frozenset(code for bit, code in enumerate(STATUS_BITS) if status_word >> bit & 1)
        floats = [self._float(block[i : i + 2]) for i in range(3, count, 2)]
        setpoint = floats[4] if self.controller else None
        return MFCReading(
            unit=str(self.device_id),
            pressure=float(floats[0]),
            temperature=float(floats[1]),
            volumetric_flow=float(floats[2]),
            mass_flow=float(floats[3]),
            setpoint=setpoint,
            gas=ALICAT_GAS_BY_INDEX.get(block[0], str(block[0])),
            status=status,
            units=self.units,
        )

    def set_flow_slpm(self, flow_slpm: float) -> None:
        if not self.controller:
            raise AlicatUnsupportedError("a meter has no setpoint", self.name)
        check_setpoint(flow_slpm, self.full_scale_slpm, self.name)
        value = flow_slpm / FLOW_UNIT_TO_SLPM[self._units["setpoint"].upper()]
        self._write(
            REG_SETPOINT, self.client.convert_to_registers(float(value), _F32, word_order="big"), "setpoint"
        )
        back = self._float(self._read(REG_SETPOINT_STATISTIC, 2, "setpoint in force"))
        if abs(back - value) > 1e-4 * max(1.0, abs(value)):
            raise AlicatError(f"setpoint not taken: asked {value:g}, unit reports {back:g}", self.name)

    def _float(self, words: list[int]) -> float:
        return float(self.client.convert_from_registers(words, _F32, word_order="big"))

    def set_gas(self, gas: str | int) -> None:
        index = gas_number(gas, self.name)
        self._command(COMMAND_GAS, index, f"gas {index}")
        got = self._read(REG_GAS, 1, "gas")[0]
        if got != index:
            raise AlicatError(f"gas not taken: asked {index}, unit reports {got}", self.name)

    def tare(self) -> None:
        check_tare(self.read(), self.full_scale_slpm, self.name)
        self._command(COMMAND_TARE, TARE_FLOW, "tare flow")

    def hold(self) -> None:
        self._command(COMMAND_VALVE, VALVE_HOLD_CURRENT, "hold valve")

    def close_valve(self) -> None:
        self._command(COMMAND_VALVE, VALVE_HOLD_CLOSED, "hold valve closed")

    def cancel_hold(self) -> None:
        self._command(COMMAND_VALVE, VALVE_CANCEL, "cancel hold")

    def close(self) -> None:
        if self._owns_client:
            self.client.close()
