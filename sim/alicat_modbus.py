"""Alicat units as a Modbus server (pymodbus): TCP on loopback, or RTU on a pty, with the Alicat map.

Each emulated unit is a pymodbus ``SimDevice`` (device ID = the unit's Modbus ID) holding registers
1000-1212 (1-based register numbers; PDU addresses 999-1211), the map of Alicat's Modbus RTU manual
(2017 edition). An ``action`` hook fills the registers from the rig model on every read and carries out
every write: 1000/1001 command + argument (the result code then reads back from 1001), 1010-1011 the
setpoint float, which is **write-only** as in the manual (a read touching it is refused with exception
2, illegal data address); a controller reports the setpoint in force at 1211-1212, a meter has no such
registers (refused the same way). Floats are packed here with
:mod:`struct` (IEEE-754, big-endian, high word first), independently of pymodbus's client helpers
that the driver uses.

pymodbus note: the ``SimData`` addresses of pymodbus >= 3.10 are PDU addresses; the deprecated
``ModbusSequentialDataBlock`` silently subtracts one (the datastore's "+1" quirk), which is why it is
not used here.
"""

from __future__ import annotations

import asyncio
import logging
import struct
import threading
from dataclasses import dataclass

from pymodbus.constants import ExcCodes
from pymodbus.server import ModbusSerialServer, ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from sim.alicat_gases import GAS_BY_NUMBER, NUMBER_OF_GAS
from sim.null_modem import NullModem
from sim.rig_model import STANDARD_PRESSURE_PSIA, SimRig

log = logging.getLogger(__name__)

FIRST_PDU = 999  # register 1000
LAST_PDU = 1211  # register 1212
SETPOINT_WRITE = (1010, 1011)
"""Write-only registers: the setpoint to write."""
SETPOINT_IN_FORCE = (1211, 1212)
"""The controller's setpoint statistic (read-only); absent on a meter."""


def _touches(first_register: int, count: int, registers: tuple[int, int]) -> bool:
    return first_register <= registers[1] and registers[0] <= first_register + count - 1


OK, INVALID_COMMAND, INVALID_SETTING, UNSUPPORTED = 0, 32769, 32770, 32771

STATUS_BIT = {
    "TOV": 0,
    "VOV": 2,
    "MOV": 4,
    "POV": 6,
    "OVR": 7,
    "HLD": 8,
    "ADC": 9,
    "EXH": 10,
    "OPL": 11,
    "TMF": 12,
}


def float_registers(value: float) -> list[int]:
    """IEEE-754 single, big-endian, high word first."""
    raw = struct.pack(">f", value)
    return [int.from_bytes(raw[0:2], "big"), int.from_bytes(raw[2:4], "big")]


def registers_float(words: list[int]) -> float:
    return struct.unpack(">f", words[0].to_bytes(2, "big") + words[1].to_bytes(2, "big"))[0]


@dataclass
class ModbusUnit:
    """One emulated Modbus unit bound to a flow channel of the rig model."""

    device_id: int
    channel: str
    last_result: int = OK


class AlicatModbusServer:
    """A pymodbus server in its own thread: ``framing="tcp"`` on 127.0.0.1 (port chosen by the OS unless
    given; see :attr:`address`) or ``framing="rtu"`` behind a :class:`NullModem` (open :attr:`port`)."""

    def __init__(self, model: SimRig, units: list[ModbusUnit], port: int = 0, framing: str = "tcp") -> None:
        if framing not in ("tcp", "rtu"):
            raise ValueError(f"framing {framing!r}: allowed tcp, rtu")
        self.model = model
        self.units = {u.device_id: u for u in units}
        self.framing = framing
        self._port = port
        self.address: tuple[str, int] = ("127.0.0.1", port)
        self._modem = NullModem().start() if framing == "rtu" else None
        self.port: str | None = self._modem.host_port if self._modem else None
        """The serial port a driver opens (RTU only)."""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: ModbusTcpServer | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="alicat-modbus", daemon=True)
        self._error: BaseException | None = None

    def start(self) -> AlicatModbusServer:
        self._thread.start()
        self._ready.wait(10.0)
        if self._error is not None:
            raise RuntimeError(f"Modbus emulator failed to start: {self._error}")
        return self

    def close(self) -> None:
        if self._loop is not None and self._server is not None:
            asyncio.run_coroutine_threadsafe(self._server.shutdown(), self._loop).result(5.0)
        self._thread.join(5.0)
        if self._modem is not None:
            self._modem.close()

    def _run(self) -> None:
        try:
            asyncio.run(self._serve())
        except BaseException as exc:  # reported by start()
            self._error = exc
            self._ready.set()

    async def _serve(self) -> None:
        self._loop = asyncio.get_running_loop()
        devices = [
            SimDevice(
                unit.device_id,
                simdata=[
                    SimData(FIRST_PDU, count=LAST_PDU - FIRST_PDU + 1, values=0, datatype=DataType.REGISTERS)
                ],
                action=self._action_for(unit),
            )
            for unit in self.units.values()
        ]
        if self._modem is not None:
            self._server = ModbusSerialServer(devices, port=self._modem.device_port, baudrate=19200)
        else:
            self._server = ModbusTcpServer(devices, address=("127.0.0.1", self._port))
        await self._server.serve_forever(background=True)
        sockets = getattr(self._server.transport, "sockets", None)
        if sockets:
            self.address = ("127.0.0.1", int(sockets[0].getsockname()[1]))
        self._ready.set()
        await self._server.serving

    def _action_for(self, unit: ModbusUnit):
        async def action(function_code, start_address, address, count, registers, set_values):
            with self.model.lock:
                if set_values:
                    return self._write(unit, address, list(set_values), registers, start_address)
                refused = self._refused_read(unit, address + 1, count)
                if refused is not None:
                    return refused
                self._fill(unit, registers, start_address)
            return None

        return action

    def _refused_read(self, unit: ModbusUnit, register: int, count: int) -> ExcCodes | None:
        if _touches(register, count, SETPOINT_WRITE):
            return ExcCodes.ILLEGAL_ADDRESS
        if not self.model.flows[unit.channel].controller and _touches(register, count, SETPOINT_IN_FORCE):
            return ExcCodes.ILLEGAL_ADDRESS
        return None

    def _fill(self, unit: ModbusUnit, registers: list[int], start: int) -> None:
        """Write the live state of ``unit`` into its register block."""
        self.model.advance()
        channel = self.model.flows[unit.channel]

        def put(register: int, words: list[int]) -> None:
            offset = register - 1 - start
            registers[offset : offset + len(words)] = words

        mass = channel.reading_slpm()
        pressure = STANDARD_PRESSURE_PSIA + 0.3 * channel.flow_slpm / channel.full_scale_slpm
        status = 0
        if channel.hold != "none":
            status |= 1 << STATUS_BIT["HLD"]
        if mass > channel.full_scale_slpm:
            status |= 1 << STATUS_BIT["MOV"]
        put(1001, [unit.last_result])
        put(1200, [NUMBER_OF_GAS[channel.gas]])
        put(1201, [status >> 16 & 0xFFFF, status & 0xFFFF])
        put(1203, float_registers(pressure))
        put(1205, float_registers(21.9))
        put(1207, float_registers(mass * 295.05 / 298.15 * STANDARD_PRESSURE_PSIA / pressure))
        put(1209, float_registers(mass))
        if channel.controller:
            put(1211, float_registers(channel.setpoint_slpm))

    def _write(self, unit: ModbusUnit, address: int, values: list[int], registers: list[int], start: int):
        t = self.model.now()
        channel = self.model.flows[unit.channel]
        register = address + 1
        if register == 1000 and len(values) == 2:
            unit.last_result = self._command(unit, values[0], values[1])
            return None
        if register == 1010 and len(values) == 2:
            value = registers_float(values)
            if not channel.controller or not value >= 0:
                return ExcCodes.ILLEGAL_VALUE
            channel.set_setpoint(t, value)
            return None
        return ExcCodes.ILLEGAL_ADDRESS

    def _command(self, unit: ModbusUnit, command: int, argument: int) -> int:
        t = self.model.now()
        channel = self.model.flows[unit.channel]
        if command == 1:
            if argument not in GAS_BY_NUMBER:
                return INVALID_SETTING
            channel.gas = GAS_BY_NUMBER[argument]
            return OK
        if command == 4:
            return OK if argument in (0, 1, 2) else INVALID_SETTING
        if command == 5:
            channel.totalizer_sl = 0.0
            return OK
        if command == 6:
            holds = {0: "none", 1: "closed", 2: "position"}
            if argument not in holds:
                return UNSUPPORTED if argument == 3 else INVALID_SETTING
            channel.set_hold(t, holds[argument])
            return OK
        return INVALID_COMMAND
