"""An Alicat MFC bus emulated on a pseudo-terminal, byte for byte (``docs/protocols.md``).

Several units share one pty, as they share one RS-485 bus on the rig; each unit answers only to its
own ID, in its own firmware dialect, from the state of a :class:`sim.rig_model.FlowChannel`. This
module is written from the protocol facts, not from the driver: it never imports ``instruments``.

Dialects (:data:`DIALECTS`):

- ``10v20`` (V10): signed, zero-padded numbers (``+014.62``), ``LS`` setpoint (``A +cur +req 12
  SLPM``), ``GS`` gas select (``A 15 C2H4 Ethylene``), ``??D*`` data-frame layout, ``??M*`` info.
- ``5v12`` (V5): unsigned numbers (``014.70``), legacy ``S`` and ``G`` answered with a data frame,
  no ``??D*`` (``?``), a blank line before ``?``, and any ``L...`` command locks the display (the
  frame shows ``LCK`` until ``U``), as the manual warns.

Faults (:meth:`AlicatBus.inject`): ``silence`` (no reply), ``garbled`` (random bytes), ``slow``
(reply after ``slow_reply_s`` real seconds), ``reject`` (``?``), ``foreign`` (the reply carries
another unit's ID), ``nul`` (NUL bytes before the reply).
"""

from __future__ import annotations

import logging
import os
import select
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from sim.alicat_gases import GAS_BY_NUMBER, LONG_NAME
from sim.rig_model import STANDARD_PRESSURE_PSIA, SimRig

log = logging.getLogger(__name__)

FAULTS = ("silence", "garbled", "slow", "reject", "foreign", "nul")


@dataclass(frozen=True)
class Dialect:
    """How one firmware generation talks."""

    version: str
    ve_text: str
    signed: bool
    modern: bool  # LS / GS / ??D*; L commands are safe
    status_order_reversed: bool
    blank_before_reject: bool


DIALECTS: dict[str, Dialect] = {
    "10v20": Dialect("10v20", "10v20.0-R24 Jan  9 2025,15:04:07", True, True, False, False),
    "5v12": Dialect("5v12", "5v12.0-R22 Nov 30 2016,16:04:20", False, False, True, True),
}


def _decimals(full_scale: float) -> int:
    """Alicat shows about four significant digits of full scale."""
    digits = len(str(int(full_scale))) if full_scale >= 1 else 1
    return max(0, 4 - digits)


@dataclass
class EmulatedUnit:
    """One Alicat unit on the bus, bound to a flow channel of the rig model."""

    unit_id: str
    channel: str
    dialect: Dialect
    totalizer: bool = False
    locked: bool = False
    tare_offset_slpm: float = 0.0
    faults: deque[str | None] = field(default_factory=deque)
    """Faults of the next replies, in order (None: a normal reply)."""
    persistent_fault: str | None = None
    slow_reply_s: float = 0.3

    def next_fault(self) -> str | None:
        if self.faults:
            return self.faults.popleft()
        return self.persistent_fault


class AlicatBus:
    """Units on one pty. ``port`` is the slave's path; open it with pyserial like a real port."""

    def __init__(self, model: SimRig, units: list[EmulatedUnit], seed: int = 0) -> None:
        ids = [u.unit_id for u in units]
        if len(set(ids)) != len(ids):
            raise ValueError(f"unit IDs on one bus must differ: {ids}")
        self.model = model
        self.units = {u.unit_id: u for u in units}
        self._rng = np.random.default_rng(seed)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # raw before anything is written: no echo, no CR/LF translation
        self.port = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=f"alicat-bus {self.port}", daemon=True)
        self.commands: list[bytes] = []  # every command line received, for tests and logs

    def start(self) -> AlicatBus:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def inject(
        self, unit_id: str, fault: str, count: int | None = 1, slow_reply_s: float | None = None
    ) -> None:
        """Make the next ``count`` replies of ``unit_id`` faulty (``count=None``: until cleared)."""
        if fault not in FAULTS:
            raise ValueError(f"fault {fault!r}: allowed {', '.join(FAULTS)}")
        unit = self.units[unit_id]
        if slow_reply_s is not None:
            unit.slow_reply_s = slow_reply_s
        if count is None:
            unit.persistent_fault = fault
        else:
            unit.faults.extend([fault] * count)

    def clear_faults(self, unit_id: str | None = None) -> None:
        for unit in self.units.values() if unit_id is None else [self.units[unit_id]]:
            unit.faults.clear()
            unit.persistent_fault = None

    # --- the wire -------------------------------------------------------------------------------
    def _serve(self) -> None:
        buffer = b""
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.05)
                if not ready:
                    continue
                chunk = os.read(self._master, 4096)
            except OSError:
                return
            buffer += chunk
            while b"\r" in buffer:
                line, buffer = buffer.split(b"\r", 1)
                self._handle(line.replace(b"\n", b"").replace(b"\x00", b""))

    def _write(self, data: bytes) -> None:
        try:
            os.write(self._master, data)
        except OSError as exc:
            log.debug("alicat bus write failed: %s", exc)

    def _handle(self, line: bytes) -> None:
        if not line:
            return
        self.commands.append(line)
        try:
            text = line.decode("ascii")
        except UnicodeDecodeError:
            return
        unit = self.units.get(text[0])
        if unit is None:
            return  # nobody with that ID on the bus: silence, as on RS-485
        with self.model.lock:
            lines = self._respond(unit, text[1:])
        fault = unit.next_fault()
        if fault == "silence":
            return
        if fault == "slow":
            time.sleep(unit.slow_reply_s)
        if fault == "reject":
            lines = ["?"]
        if fault == "foreign":
            other = next((u for u in sorted(self.units) if u != unit.unit_id), "Z")
            lines = [other + reply[1:] if reply.startswith(unit.unit_id) else reply for reply in lines]
        payload = b"".join(reply.encode("ascii") + b"\r" for reply in lines)
        if fault == "garbled":
            payload = bytes(self._rng.integers(0, 256, size=max(8, len(payload) - 1), dtype=np.uint8)) + b"\r"
        if fault == "nul":
            payload = b"\x00\x00\x00" + payload
        if lines == ["?"] and unit.dialect.blank_before_reject and fault is None:
            payload = b"\r" + payload
        self._write(payload)

    # --- the unit's behaviour ----------------------------------------------------------------
    def _respond(self, unit: EmulatedUnit, command: str) -> list[str]:
        """The reply lines (without CR) of ``unit`` to ``command`` (the text after the unit ID)."""
        t = self.model.advance()
        channel = self.model.flows[unit.channel]
        d = unit.dialect
        uid = unit.unit_id
        cmd = command.strip()
        if cmd.startswith("$$"):
            cmd = cmd[2:]
        if cmd == "":
            return [self._frame(unit)]
        if cmd == "VE":
            return [f"{uid}   {d.ve_text}"]
        if cmd == "??M*":
            return self._manufacturer(unit)
        if cmd == "??D*":
            return self._layout(unit) if d.modern else ["?"]
        if cmd.startswith("L") and not d.modern:
            unit.locked = True  # "AL..." on V1-V7 firmware is "lock display"
            return [self._frame(unit)]
        if cmd == "U":
            unit.locked = False
            return [self._frame(unit)]
        head, _, arg = cmd.partition(" ")
        arg = arg.strip()
        if head == "LS" and d.modern:
            if not channel.controller:
                return ["?"]
            if arg:
                value = _number(arg)
                if value is None or value < 0:
                    return ["?"]
                channel.set_setpoint(t, value)
            dec = _decimals(channel.full_scale_slpm)
            return [
                f"{uid} {self._num(unit, channel.reading_slpm(), dec)} "
                f"{self._num(unit, channel.setpoint_slpm, dec)} 12 SLPM"
            ]
        if head == "S":
            value = _number(arg)
            if not channel.controller or value is None or value < 0:
                return ["?"]
            channel.set_setpoint(t, value)
            return [self._frame(unit)]
        if head in ("GS", "G"):
            if head == "GS" and not d.modern:
                return ["?"]
            if not arg.isdigit() or int(arg) not in GAS_BY_NUMBER:
                return ["?"]
            channel.gas = GAS_BY_NUMBER[int(arg)]
            if head == "GS":
                return [f"{uid} {int(arg)} {channel.gas} {LONG_NAME[channel.gas]}"]
            return [self._frame(unit)]
        if cmd == "T":
            unit.tare_offset_slpm = -channel.reading_slpm()  # a tare with gas flowing zeroes wrongly
            return [self._frame(unit)]
        if cmd == "T 1" and unit.totalizer:
            channel.totalizer_sl = 0.0
            return [self._frame(unit)]
        if cmd in ("HP", "HC", "C") and channel.controller:
            channel.set_hold(t, {"HP": "position", "HC": "closed", "C": "none"}[cmd])
            return [self._frame(unit)]
        return ["?"]

    def _num(self, unit: EmulatedUnit, value: float, decimals: int, width: int = 7) -> str:
        if unit.dialect.signed:
            return f"{value:+0{width}.{decimals}f}"
        text = f"{abs(value):0{width - 1}.{decimals}f}"
        return ("-" + text[1:] if text[0] == "0" else "-" + text) if value < 0 else text

    def _frame(self, unit: EmulatedUnit) -> str:
        channel = self.model.flows[unit.channel]
        mass = channel.reading_slpm() + unit.tare_offset_slpm
        pressure = STANDARD_PRESSURE_PSIA + 0.3 * channel.flow_slpm / channel.full_scale_slpm
        pressure += float(self._rng.normal(0.0, 0.005))
        temperature = 21.9 + float(self._rng.normal(0.0, 0.01))
        volumetric = mass * (temperature + 273.15) / 298.15 * STANDARD_PRESSURE_PSIA / pressure
        dec = _decimals(channel.full_scale_slpm)
        fields = [
            unit.unit_id,
            self._num(unit, pressure, 2),
            self._num(unit, temperature, 2),
            self._num(unit, volumetric, dec),
            self._num(unit, mass, dec),
        ]
        if channel.controller:
            fields.append(self._num(unit, channel.setpoint_slpm, dec))
        if unit.totalizer:
            fields.append(self._num(unit, channel.totalizer_sl, 1, width=10))
        fields.append(channel.gas)
        codes = []
        if channel.hold != "none":
            codes.append("HLD")
        if unit.locked:
            codes.append("LCK")
        if mass > channel.full_scale_slpm:
            codes.append("MOV")
        if volumetric > channel.full_scale_slpm:
            codes.append("VOV")
        codes.sort(reverse=unit.dialect.status_order_reversed)
        # V10 pads the gas column; 5v12 uses single spaces
        sep = "     " if unit.dialect.modern else " "
        return " ".join(fields[:-1]) + sep + " ".join([fields[-1], *codes])

    def _layout(self, unit: EmulatedUnit) -> list[str]:
        channel = self.model.flows[unit.channel]
        dec = _decimals(channel.full_scale_slpm)
        uid = unit.unit_id
        rows = [
            ("002", "Abs Press", "7/2 010 02 PSIA"),
            ("003", "Flow Temp", "7/2 002 02 `C"),
            ("004", "Volu Flow", f"7/{dec} 012 02 LPM"),
            ("005", "Mass Flow", f"7/{dec} 012 02 SLPM"),
        ]
        if channel.controller:
            rows.append(("037", "Mass Flow Setpt", f"7/{dec} 012 02 SLPM"))
        if unit.totalizer:
            rows.append(("009", "Mass Total", "10/1 061 02 SL"))
        lines = [
            f"{uid} D00 ID_ NAME______________________ TYPE_______ WIDTH NOTES",
            f"{uid} D01 700 Unit ID                    string           1",
        ]
        for i, (code, name, notes) in enumerate(rows, start=2):
            lines.append(f"{uid} D{i:02d} {code} {name:<26} s decimal   {notes}")
        lines.append(f"{uid} D{len(rows) + 2:02d} 703 Gas                        string           6")
        return lines

    def _manufacturer(self, unit: EmulatedUnit) -> list[str]:
        channel = self.model.flows[unit.channel]
        kind = "MC" if channel.controller else "M"
        uid = unit.unit_id
        info = [
            "Alicat Scientific",
            "www.alicat.com",
            "Ph   520-290-6060",
            "Fax  520-290-0109",
            f"Model Number {kind}-{channel.full_scale_slpm:g}SLPM-D",
            f"Serial Number {100000 + ord(uid)}",
            "Date Manufactured 01/15/2016",
            "Date Calibrated   03/02/2024",
            "Calibrated By JS",
            f"Software {unit.dialect.ve_text.split(' ')[0]}",
        ]
        return [f"{uid} M{i:02d} {text}" for i, text in enumerate(info)]


def _number(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if np.isfinite(value) else None
