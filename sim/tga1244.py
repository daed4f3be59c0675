"""A wire-level emulator of the Aim-TTI TGA1244 on a pseudo-terminal.

The driver opens ``resource_name`` (``ASRL/dev/pts/N::INSTR``) through pyvisa-py exactly as it opens the
real unit's serial port. This module parses the command set itself (it must not reuse the driver):

- commands end in LF; ``;`` separates commands on a line; case-insensitive; white space is ignored
  except inside a mnemonic (``wavfreq 955``, ``WAVFREQ955`` and `` WAVFREQ  955 `` are the same);
- ``SETUPCH n`` selects the channel that later commands apply to (channel 1 after power-up);
- set commands produce no reply; queries answer one line ending in CR LF;
- a 256-byte input queue: XOFF is sent when 200 bytes are queued, XON when 100 are free again; bytes
  beyond 256 are lost and set the error register;
- a bad mnemonic or an out-of-range value sets the execution error register (``EER?`` returns the
  code and clears it) and leaves the setting unchanged.

Error codes (our choice: the TGA1244 manual's numbers are unconfirmed): see ``ERR_*``.

The rig model reads the speaker drives through :meth:`TGA1244Emulator.outputs` or a callback given to
:meth:`TGA1244Emulator.subscribe`; both give the REAL output at a high-impedance input (what the
amplifier sees), whatever the ``ZLOAD`` setting.
"""

from __future__ import annotations

import logging
import math
import os
import re
import select
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from foundation.config.forcing import Fgen
from sim.tga1244_commands import UnitSpelling, unit_speaking

log = logging.getLogger(__name__)

XON = 0x11
XOFF = 0x13
QUEUE_BYTES = 256
XOFF_AT_BYTES = 200
XON_FREE_BYTES = 100

ERR_UNKNOWN_COMMAND = 100
ERR_OUT_OF_RANGE = 101
ERR_BAD_ARGUMENT = 102
ERR_QUEUE_OVERFLOW = 103
ERR_LOCK = 104

_READ_CHUNK_BYTES = 16  # a UART receive FIFO
_SOURCE_OHM = 50.0
_MAX_EMF_VPP = 20.0  # open-circuit amplitude range 2 mV .. 20 Vpp
_MIN_EMF_VPP = 0.002
_MAX_EMF_OFFSET_V = 10.0
_FREQ_RANGE_HZ = (1e-4, 16e6)
_WAVES = {
    "SINE",
    "SQUARE",
    "TRIANG",
    "DC",
    "POSRMP",
    "NEGRMP",
    "COSINE",
    "HAVSIN",
    "HAVCOS",
    "SINC",
    "PULSE",
    "PULSTRN",
    "ARB",
    "SEQ",
}
_COMMAND = re.compile(r"(\*?[A-Z]+)(\?)?(.*)", re.DOTALL)


@dataclass(frozen=True)
class ChannelOutput:
    """One channel as the amplifier input (high impedance) sees it."""

    waveform: str
    freq_hz: float
    """Running frequency (a locked slave runs at its master's frequency)."""
    amplitude_vpp: float
    """Real peak-to-peak voltage at a high-impedance input."""
    offset_v: float
    phase_deg: float
    """Set phase; relative to the master when ``locked``."""
    output_on: bool
    lock_mode: str
    locked: bool


class _Channel:
    """Settings as the instrument holds them (amplitude in the selected unit at the selected load)."""

    def __init__(self) -> None:
        self.wave = "SINE"
        self.freq_hz = 1000.0
        self.ampl = 1.0
        self.unit = "VPP"
        self.offset_v = 0.0
        self.phase_deg = 0.0
        self.zload = "50"  # factory default of the front panel: a 50 ohm load
        self.output = "OFF"
        self.lockmode = "INDEP"

    def load_ohm(self) -> float:
        return float(self.zload) if self.zload in ("50", "600") else math.inf

    def emf_per_setting(self) -> float:
        """Open-circuit volts per volt of setting at this load."""
        r = self.load_ohm()
        return 1.0 if math.isinf(r) else (r + _SOURCE_OHM) / r

    def amplitude_emf_vpp(self, ampl: float | None = None, unit: str | None = None) -> float:
        value = self.ampl if ampl is None else ampl
        unit = self.unit if unit is None else unit
        if unit == "VRMS":
            vpp = value * 2.0 * math.sqrt(2.0)
        elif unit == "DBM":  # dBm into the load setting (50 ohm reference)
            r = 50.0 if math.isinf(self.load_ohm()) else self.load_ohm()
            vpp = 2.0 * math.sqrt(2.0) * math.sqrt(1e-3 * 10 ** (value / 10.0) * r)
        else:
            vpp = value
        return vpp * self.emf_per_setting()


class CommandError(Exception):
    """A command the instrument rejects; ``code`` goes to the error register."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


class TGA1244Emulator:
    """The emulated unit on a pty. Use as a context manager or call :meth:`start` / :meth:`close`.

    Options model what varies between units and firmware (all unconfirmed on the real TGA1244):
    ``high_z_token`` (ZLOAD argument for high impedance), ``freq_mnemonic``, ``readback`` (answers
    ``ZLOAD?``, ``AMPUNIT?`` and the other setting queries), ``ampunit`` (knows ``AMPUNIT``),
    ``error_queries`` (knows ``EER?``/``QER?``/``*IDN?``), and ``command_time_s`` (processing time per
    command, real seconds: makes the input queue fill so that XON/XOFF matters).
    """

    def __init__(
        self,
        *,
        high_z_token: str = UnitSpelling.high_z_token,
        freq_mnemonic: str = UnitSpelling.freq_mnemonic,
        readback: bool = UnitSpelling.readback,
        ampunit: bool = True,
        error_queries: bool = True,
        command_time_s: float = 0.0,
        identity: str = "THURLBY THANDAR, TGA1244, 0, 1.10 (simulated)",
    ) -> None:
        self.high_z_token = high_z_token.upper()
        self.freq_mnemonic = freq_mnemonic.upper()
        self.readback = readback
        self.ampunit = ampunit
        self.error_queries = error_queries
        self.command_time_s = command_time_s
        self.identity = identity
        self._channels = {n: _Channel() for n in (1, 2, 3, 4)}
        self._selected = 1
        self._lockstat = False
        self._eer = 0
        self._qer = 0
        self._state_lock = threading.RLock()
        self._subscribers: list[Callable[[dict[int, ChannelOutput]], None]] = []
        self.received: list[bytes] = []
        """Every line received and executed, exactly as on the wire (with its LF)."""
        self.xoff_sent = 0
        """How many times the queue filled up to the XOFF threshold."""
        self.bytes_lost = 0
        """Bytes dropped because the 256-byte input queue was full."""
        self._queue = bytearray()
        self._queue_cond = threading.Condition()
        self._xoff_active = False
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)

    @classmethod
    def from_config(cls, fgen: Fgen, **options: Any) -> TGA1244Emulator:
        """An emulated unit of :mod:`sim.tga1244_commands` that speaks the spellings the rig's driver
        sends (``fgen.commands``); spellings no manual gives are refused (:class:`ConfigError`)."""
        unit = unit_speaking(fgen.commands)
        options.setdefault("high_z_token", unit.high_z_token)
        options.setdefault("freq_mnemonic", unit.freq_mnemonic)
        options.setdefault("readback", unit.readback)
        return cls(**options)

    # --- life cycle ----------------------------------------------------------------------------
    @property
    def resource_name(self) -> str:
        """The VISA resource name pyvisa-py opens: ``ASRL/dev/pts/N::INSTR``."""
        return f"ASRL{self.port}::INSTR"

    def start(self) -> TGA1244Emulator:
        for target, name in ((self._receive_loop, "tga1244-rx"), (self._execute_loop, "tga1244-exec")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def close(self) -> None:
        self._stop.set()
        with self._queue_cond:
            self._queue_cond.notify_all()
        for thread in self._threads:
            thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> TGA1244Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- observers -----------------------------------------------------------------------------
    def subscribe(self, callback: Callable[[dict[int, ChannelOutput]], None]) -> None:
        """Call ``callback(outputs)`` (from the emulator's thread) after every line that changed state."""
        self._subscribers.append(callback)

    def outputs(self) -> dict[int, ChannelOutput]:
        """The four channels as the amplifier input sees them now."""
        with self._state_lock:
            master = next((n for n, c in self._channels.items() if c.lockmode == "MASTER"), None)
            result = {}
            for n, ch in self._channels.items():
                locked = self._lockstat and master is not None and ch.lockmode in ("MASTER", "SLAVE")
                freq = self._channels[master].freq_hz if locked and ch.lockmode == "SLAVE" else ch.freq_hz
                result[n] = ChannelOutput(
                    waveform=ch.wave,
                    freq_hz=freq,
                    amplitude_vpp=ch.amplitude_emf_vpp(),
                    offset_v=ch.offset_v * ch.emf_per_setting(),
                    phase_deg=ch.phase_deg,
                    output_on=ch.output in ("ON", "NORMAL", "INVERT"),
                    lock_mode=ch.lockmode,
                    locked=locked,
                )
            return result

    @property
    def selected_channel(self) -> int:
        return self._selected

    @property
    def error_register(self) -> int:
        """The execution error register, without clearing it."""
        return self._eer

    def clear_log(self) -> None:
        self.received.clear()

    # --- wire ----------------------------------------------------------------------------------
    def _send(self, data: bytes) -> None:
        with self._write_lock:
            try:
                os.write(self._master, data)
            except OSError:
                pass

    @property
    def host_honours_xoff(self) -> bool:
        """True when the host side of the pty has XON/XOFF output flow control (IXON) on."""
        try:
            return bool(termios.tcgetattr(self._slave)[0] & termios.IXON)
        except termios.error:
            return False

    def _receive_loop(self) -> None:
        # A pty has no wire delay: a burst the host wrote before our XOFF is already buffered in the
        # kernel. On a real 9600 baud line the host stops within a few bytes of XOFF, so while XOFF is
        # in force we leave the host's bytes in the kernel buffer if (and only if) the host honours
        # XOFF; a host without flow control keeps "sending", and the queue overflows like the unit's.
        while not self._stop.is_set():
            if self._xoff_active and self.host_honours_xoff:
                time.sleep(0.002)
                continue
            try:
                ready, _, _ = select.select([self._master], [], [], 0.05)
                if not ready:
                    continue
                data = os.read(self._master, _READ_CHUNK_BYTES)
            except OSError:
                return
            with self._queue_cond:
                for byte in data:
                    if byte in (XON, XOFF):  # the host's own flow control: replies are tiny, ignore
                        continue
                    if len(self._queue) >= QUEUE_BYTES:
                        self._eer = ERR_QUEUE_OVERFLOW
                        self.bytes_lost += 1
                        continue
                    self._queue.append(byte)
                if len(self._queue) >= XOFF_AT_BYTES and not self._xoff_active:
                    self._xoff_active = True
                    self.xoff_sent += 1
                    self._send(bytes([XOFF]))
                self._queue_cond.notify_all()

    def _execute_loop(self) -> None:
        while not self._stop.is_set():
            with self._queue_cond:
                while b"\n" not in self._queue and not self._stop.is_set():
                    self._queue_cond.wait(0.1)
                if self._stop.is_set():
                    return
                end = self._queue.index(b"\n") + 1
                line = bytes(self._queue[:end])
                del self._queue[:end]
            changed, replies = self._execute_line(line)
            self.received.append(line)  # logged before replying: a client that got its reply sees the log
            for reply in replies:
                self._send(reply.encode("ascii") + b"\r\n")
            with self._queue_cond:
                if self._xoff_active and QUEUE_BYTES - len(self._queue) >= XON_FREE_BYTES:
                    self._xoff_active = False
                    self._send(bytes([XON]))
            if changed:
                snapshot = self.outputs()
                for callback in list(self._subscribers):
                    try:
                        callback(snapshot)
                    except Exception:  # an observer must not stop the instrument
                        log.exception("TGA1244 emulator subscriber failed")

    # --- parsing -------------------------------------------------------------------------------
    def _execute_line(self, line: bytes) -> tuple[bool, list[str]]:
        """Run every command of one line; (a setting changed, the replies of its queries)."""
        text = line.decode("ascii", errors="replace").rstrip("\r\n")
        changed = False
        replies: list[str] = []
        for command in text.split(";"):
            if not command.strip():
                continue
            if self.command_time_s:
                time.sleep(self.command_time_s)
            try:
                reply = self._execute(command)
            except CommandError as exc:
                log.debug("TGA1244 emulator rejects %r: %s", command, exc)
                self._eer = exc.code
                continue
            if reply is None:
                changed = True
            else:
                replies.append(reply)
        return changed, replies

    def _execute(self, command: str) -> str | None:
        """One command; returns the reply of a query, ``None`` for a set command."""
        stripped = command.strip().upper()
        match = _COMMAND.fullmatch(stripped)
        if match is None:
            raise CommandError(ERR_UNKNOWN_COMMAND, f"not a command: {command!r}")
        mnemonic, query, rest = match.group(1), bool(match.group(2)), match.group(3)
        argument = "".join(rest.split())  # white space is ignored outside mnemonics
        with self._state_lock:
            if query:
                if argument:
                    raise CommandError(ERR_BAD_ARGUMENT, f"{mnemonic}? takes no argument")
                return self._query(mnemonic)
            self._set(mnemonic, argument)
            return None

    def _query(self, mnemonic: str) -> str:
        ch = self._channels[self._selected]
        if mnemonic == "*IDN" and self.error_queries:
            return self.identity
        if mnemonic == "EER" and self.error_queries:
            code, self._eer = self._eer, 0
            return str(code)
        if mnemonic == "QER" and self.error_queries:
            code, self._qer = self._qer, 0
            return str(code)
        if self.readback:
            values = {
                "WAVE": ch.wave,
                self.freq_mnemonic: _fmt(ch.freq_hz),
                "AMPL": _fmt(ch.ampl),
                "DCOFFS": _fmt(ch.offset_v),
                "PHASE": _fmt(ch.phase_deg),
                "ZLOAD": ch.zload,
                "OUTPUT": ch.output,
                "LOCKMODE": ch.lockmode,
                "LOCKSTAT": "ON" if self._lockstat else "OFF",
                "SETUPCH": str(self._selected),
            }
            if self.ampunit:
                values["AMPUNIT"] = ch.unit
            if mnemonic in values:
                return values[mnemonic]
        raise CommandError(ERR_UNKNOWN_COMMAND, f"unknown query {mnemonic}?")

    def _set(self, mnemonic: str, argument: str) -> None:
        ch = self._channels[self._selected]
        if mnemonic == "SETUPCH":
            value = _number(argument)
            if value not in (1.0, 2.0, 3.0, 4.0):
                raise CommandError(ERR_OUT_OF_RANGE, f"SETUPCH {argument}: channels are 1..4")
            self._selected = int(value)
        elif mnemonic == "WAVE":
            ch.wave = _token(argument, _WAVES)
        elif mnemonic == self.freq_mnemonic:
            ch.freq_hz = _in_range(_number(argument), *_FREQ_RANGE_HZ)
        elif mnemonic == "AMPL":
            value = _number(argument)
            _in_range(ch.amplitude_emf_vpp(ampl=value), _MIN_EMF_VPP, _MAX_EMF_VPP)
            ch.ampl = value
        elif mnemonic == "DCOFFS":
            value = _number(argument)
            limit = _MAX_EMF_OFFSET_V / ch.emf_per_setting()
            ch.offset_v = _in_range(value, -limit, limit)
        elif mnemonic == "PHASE":
            ch.phase_deg = _in_range(_number(argument), -360.0, 360.0)
        elif mnemonic == "ZLOAD":
            tokens = {"50", "600", self.high_z_token}
            token = argument if argument in tokens else _numeric_token(argument, tokens)
            ch.zload = token
        elif mnemonic == "AMPUNIT" and self.ampunit:
            ch.unit = _token(argument, {"VPP", "VRMS", "DBM"})
        elif mnemonic == "OUTPUT":
            ch.output = _token(argument, {"ON", "OFF", "NORMAL", "INVERT"})
        elif mnemonic == "LOCKMODE":
            ch.lockmode = _token(argument, {"INDEP", "MASTER", "SLAVE"})
        elif mnemonic == "LOCKSTAT":
            state = _token(argument, {"ON", "OFF"})
            if state == "ON":
                masters = [n for n, c in self._channels.items() if c.lockmode == "MASTER"]
                if len(masters) != 1:
                    raise CommandError(ERR_LOCK, f"LOCKSTAT ON needs exactly one master, found {masters}")
            self._lockstat = state == "ON"
        elif mnemonic == "*RST":
            self._channels = {n: _Channel() for n in (1, 2, 3, 4)}
            self._selected = 1
            self._lockstat = False
        elif mnemonic == "*CLS" and self.error_queries:
            self._eer = self._qer = 0
        else:
            raise CommandError(ERR_UNKNOWN_COMMAND, f"unknown command {mnemonic}")


def _fmt(value: float) -> str:
    return f"{value:.10g}"


def _number(argument: str) -> float:
    try:
        value = float(argument)
    except ValueError:
        raise CommandError(ERR_BAD_ARGUMENT, f"{argument!r} is not a number") from None
    if not math.isfinite(value):
        raise CommandError(ERR_BAD_ARGUMENT, f"{argument!r} is not a finite number")
    return value


def _in_range(value: float, low: float, high: float) -> float:
    if not low <= value <= high:
        raise CommandError(ERR_OUT_OF_RANGE, f"{value:g} outside {low:g}..{high:g}")
    return value


def _token(argument: str, allowed: set[str]) -> str:
    if argument not in allowed:
        raise CommandError(ERR_BAD_ARGUMENT, f"{argument!r} is not one of {sorted(allowed)}")
    return argument


def _numeric_token(argument: str, allowed: set[str]) -> str:
    """``ZLOAD 50.0`` is ``ZLOAD 50``."""
    try:
        value = float(argument)
    except ValueError:
        raise CommandError(ERR_BAD_ARGUMENT, f"{argument!r} is not one of {sorted(allowed)}") from None
    for token in allowed:
        try:
            if float(token) == value:
                return token
        except ValueError:
            continue
    raise CommandError(ERR_OUT_OF_RANGE, f"ZLOAD {argument}: not one of {sorted(allowed)}")
