"""Aim-TTI TGA1244 four-channel arbitrary waveform generator, over pyvisa (RS232 or GPIB).

Framing (``docs/protocols.md``): commands end in LF, several commands on one line are separated
by ``;``, replies end in CR LF, set commands produce no reply. ``SETUPCH n`` selects the channel later
commands apply to: this driver sends ``SETUPCH n;...`` at the start of every line, so a stale idea of
the selection can never send a setting to the wrong channel.

Amplitudes in this API are the REAL peak-to-peak voltage at the amplifier input (high impedance). The
generator's own amplitude setting assumes its load setting (``ZLOAD``): with its 50 ohm source and a
``ZLOAD 50`` setting, the voltage into a high-impedance input is twice the setting. The driver sets the
load and the amplitude unit on connect, reads them back when the unit answers the queries, and converts.
When it cannot verify them it refuses amplitudes above ``limits.unverified_amplitude_vpp``.

Facts no public source settles (the spelling of high impedance in ``ZLOAD``, the ``ZLOAD?``/``AMPUNIT?``
queries, the error registers) come from the rig config's ``fgen.commands`` and are probed at connect.
"""

from __future__ import annotations

import logging
import math
import re
import threading
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from foundation.config.forcing import Fgen, FgenCommands, FgenLimits
from foundation.errors import CtcError, SafetyError

log = logging.getLogger(__name__)

CHANNELS = (1, 2, 3, 4)
SOURCE_IMPEDANCE_OHM = 50.0
"""Output impedance of the generator: a setting for load R gives (R + 50) / R times more into high-Z."""

WAVEFORMS = (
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
)


class FgenError(CtcError):
    """The function generator refused, rejected or did not answer a command."""


class FgenLimitError(FgenError, SafetyError):
    """A setting exceeds a configured limit; nothing was sent."""


class FgenRejectedError(FgenError):
    """The instrument's error register reported an error after a command line."""

    def __init__(self, command: str, register: str, code: int) -> None:
        super().__init__(f"TGA1244 rejected {command!r}: {register} = {code}")
        self.command = command
        self.register = register
        self.code = code


class FgenNoReplyError(FgenError):
    """A query got no reply within the timeout."""


@dataclass(frozen=True)
class ChannelSetting:
    """What this driver last commanded on one channel (``None``: not set in this session)."""

    waveform: str | None = None
    freq_hz: float | None = None
    amplitude_vpp: float | None = None
    """Real Vpp at the amplifier input."""
    offset_v: float | None = None
    phase_deg: float | None = None
    output: bool | None = None


@dataclass
class ConnectReport:
    """What the connect-time probes found."""

    identity: str | None = None
    error_register: bool = False
    ampunit_set: bool = False
    load_read_back: list[str] = field(default_factory=list)
    unit_read_back: list[str] = field(default_factory=list)
    verified: bool = False


def load_factor(load: str) -> float:
    """Real voltage into high impedance per unit of amplitude setting, for a ``ZLOAD`` setting."""
    if load == "high":
        return 1.0
    ohm = float(load)
    return (ohm + SOURCE_IMPEDANCE_OHM) / ohm


def _num(value: float) -> str:
    """A number as the instrument's NRF: up to 7 significant digits, no unit."""
    return f"{value:.7g}"


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise FgenLimitError(f"{name} = {value!r}: must be a finite number")
    return value


class TGA1244:
    """Driver of one TGA1244 on an open pyvisa message-based resource.

    Use :meth:`open` to open the resource from the rig's ``fgen`` section and run :meth:`connect`.
    ``resource`` needs ``write(str)``, ``read() -> str`` and a ``timeout`` attribute in ms (pyvisa).
    """

    channels = CHANNELS

    def __init__(self, resource: Any, fgen: Fgen | None = None) -> None:
        self.fgen = fgen if fgen is not None else Fgen()
        self._resource = resource
        self._lock = threading.RLock()
        self._settings = {ch: ChannelSetting() for ch in CHANNELS}
        self._factor = load_factor(self.fgen.load)
        self.report = ConnectReport()
        self.locked = False

    # --- opening -------------------------------------------------------------------------------
    @classmethod
    def open(cls, fgen: Fgen, resource_name: str | None = None, *, configure: bool = True) -> TGA1244:
        """Open ``resource_name`` (default ``fgen.resource``) with pyvisa and, if ``configure``, connect.

        RS232 resources (``ASRL...``) get 8N1, ``fgen.baud`` and XON/XOFF flow control.
        """
        import pyvisa
        from pyvisa import constants

        name = resource_name or fgen.resource
        kwargs: dict[str, Any] = {
            "write_termination": "\n",
            "read_termination": "\r\n",
            "timeout": int(fgen.timeout_s * 1000),
        }
        if name.upper().startswith("ASRL"):
            kwargs.update(
                baud_rate=fgen.baud,
                data_bits=8,
                parity=constants.Parity.none,
                stop_bits=constants.StopBits.one,
                flow_control=constants.ControlFlow.xon_xoff,
            )
        try:
            manager = pyvisa.ResourceManager(fgen.visa_library)
            resource = manager.open_resource(name, **kwargs)
        except (pyvisa.Error, OSError, ValueError) as exc:
            raise FgenError(f"fgen.resource = {name!r}: cannot open it: {exc}") from exc
        device = cls(resource, fgen)
        if configure:
            try:
                device.connect()
            except BaseException:
                device.close()
                raise
        return device

    def close(self) -> None:
        """Close the VISA resource (outputs are left as they are)."""
        with self._lock:
            self._resource.close()

    def __enter__(self) -> TGA1244:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- wire ----------------------------------------------------------------------------------
    def _write(self, line: str) -> None:
        import pyvisa

        log.debug("TGA1244 <- %s", line)
        try:
            self._resource.write(line)
        except (pyvisa.Error, OSError) as exc:
            raise FgenError(f"TGA1244: cannot send {line!r}: {exc}") from exc

    def _query(self, line: str, timeout_s: float | None = None) -> str:
        """Send a line ending in a query and read its one-line reply."""
        import pyvisa

        with self._lock:
            previous = self._resource.timeout
            if timeout_s is not None:
                self._resource.timeout = int(timeout_s * 1000)
            try:
                self._write(line)
                reply = self._resource.read().strip()
            except pyvisa.errors.VisaIOError as exc:
                raise FgenNoReplyError(
                    f"TGA1244: no reply to {line!r} within "
                    f"{(timeout_s or self.fgen.timeout_s):g} s ({exc.abbreviation})"
                ) from exc
            finally:
                self._resource.timeout = previous
        log.debug("TGA1244 -> %s", reply)
        return reply

    def _probe(self, line: str) -> str | None:
        """A query that a unit may not support: ``None`` when it stays unanswered."""
        try:
            return self._query(line, timeout_s=self.fgen.probe_timeout_s)
        except FgenNoReplyError:
            log.info("TGA1244 did not answer %r: treated as unsupported", line)
            if self.report.error_register:
                # the unanswered query set the register: clear it so that no later line is blamed
                self._read_error_register("EER?")
            return None

    def _read_error_register(self, register: str) -> int:
        reply = self._query(register)
        match = re.search(r"-?\d+", reply)
        if match is None:
            raise FgenError(f"TGA1244: reply {reply!r} to {register} is not a number")
        return int(match.group())

    def _send(self, line: str) -> None:
        """Send a set line, then check the execution error register when the unit has one."""
        with self._lock:
            self._write(line)
            if self.report.error_register:
                code = self._read_error_register("EER?")
                if code:
                    raise FgenRejectedError(line, "EER?", code)

    # --- connect -------------------------------------------------------------------------------
    def connect(self) -> ConnectReport:
        """Probe the unit, set the load and amplitude unit on every channel, and verify them."""
        commands: FgenCommands = self.fgen.commands
        load_token = commands.high_z_token if self.fgen.load == "high" else self.fgen.load
        report = ConnectReport()
        with self._lock:
            self.report = report
            report.identity = self._probe("*IDN?")
            reply = self._probe("EER?")  # reading clears it
            report.error_register = reply is not None and re.search(r"-?\d+", reply) is not None
            self._probe("QER?")  # clears the query error register where the unit has one
            for ch in CHANNELS:
                self._send(f"SETUPCH {ch};ZLOAD {load_token}")
            report.ampunit_set = self._set_amplitude_unit()
            if commands.readback:
                for ch in CHANNELS:
                    load = self._probe(f"SETUPCH {ch};ZLOAD?")
                    unit = self._probe(f"SETUPCH {ch};AMPUNIT?") if load is not None else None
                    if load is None or unit is None:
                        break  # the unit does not answer read-backs: the settings stay unverified
                    report.load_read_back.append(load)
                    report.unit_read_back.append(unit)
            report.verified = (
                report.ampunit_set
                and len(report.load_read_back) == len(CHANNELS)
                and all(_same_token(r, load_token) for r in report.load_read_back)
                and all(_same_token(r, "VPP") for r in report.unit_read_back)
            )
        if not report.verified:
            log.warning(
                "TGA1244 load/amplitude unit not verified (load read back %s, unit %s): amplitudes are "
                "limited to %.3g Vpp",
                report.load_read_back,
                report.unit_read_back,
                self.fgen.limits.unverified_amplitude_vpp,
            )
        return report

    def identity(self) -> dict[str, object]:
        """What :meth:`connect` found (``*IDN?`` as answered, the verification flags) and the settings
        this session commanded on each channel."""
        report = self.report
        return {
            "idn": report.identity,
            "resource": self.fgen.resource,
            "verified": {
                "load_and_amplitude_unit": report.verified,
                "error_register": report.error_register,
                "ampunit_set": report.ampunit_set,
            },
            "load_read_back": list(report.load_read_back),
            "unit_read_back": list(report.unit_read_back),
            "channels": {str(ch): asdict(self._settings[ch]) for ch in CHANNELS},
        }

    def inspect(self) -> dict[str, object]:
        """Read-only probes, nothing set: ``*IDN?`` and, where ``fgen.commands.readback``, each
        channel's ``ZLOAD?``, ``AMPUNIT?`` and ``OUTPUT?`` (None where the unit does not answer)."""
        with self._lock:
            found: dict[str, object] = {"idn": self._probe("*IDN?")}
            if self.fgen.commands.readback:
                for mnemonic in ("ZLOAD", "AMPUNIT", "OUTPUT"):
                    found[mnemonic.lower()] = [self._probe(f"SETUPCH {ch};{mnemonic}?") for ch in CHANNELS]
        return found

    def _set_amplitude_unit(self) -> bool:
        """``AMPUNIT VPP`` on every channel; False when the unit rejects it (or cannot say)."""
        if not self.report.error_register:
            # Without an error register a rejected AMPUNIT is invisible: send it, trust only a read-back.
            for ch in CHANNELS:
                self._write(f"SETUPCH {ch};AMPUNIT VPP")
            return self.fgen.commands.readback
        try:
            for ch in CHANNELS:
                self._send(f"SETUPCH {ch};AMPUNIT VPP")
        except FgenRejectedError as exc:
            log.warning("TGA1244 does not take AMPUNIT VPP (%s)", exc)
            return False
        return True

    # --- limits --------------------------------------------------------------------------------
    @property
    def verified(self) -> bool:
        """True when the load and amplitude unit were set and read back."""
        return self.report.verified

    @property
    def amplitude_limit_vpp(self) -> float:
        limits: FgenLimits = self.fgen.limits
        return limits.max_amplitude_vpp if self.verified else limits.unverified_amplitude_vpp

    def _check_channel(self, channel: int) -> int:
        if channel not in CHANNELS:
            raise FgenLimitError(f"channel = {channel!r}: the TGA1244 has channels 1..4")
        return int(channel)

    def _check_limits(
        self, channel: int, freq_hz: float | None, amplitude_vpp: float | None, offset_v: float | None
    ) -> None:
        limits = self.fgen.limits
        if freq_hz is not None and not limits.min_freq_hz <= freq_hz <= limits.max_freq_hz:
            raise FgenLimitError(
                f"channel {channel}: freq_hz = {freq_hz:g} is outside fgen.limits "
                f"{limits.min_freq_hz:g}..{limits.max_freq_hz:g} Hz"
            )
        if amplitude_vpp is not None:
            ceiling = self.amplitude_limit_vpp
            which = (
                "max_amplitude_vpp" if self.verified else "unverified_amplitude_vpp (settings not verified)"
            )
            if not 0.0 <= amplitude_vpp <= ceiling:
                raise FgenLimitError(
                    f"channel {channel}: amplitude_vpp = {amplitude_vpp:g} (real Vpp at the amplifier input) "
                    f"is outside 0..{ceiling:g} Vpp allowed by fgen.limits.{which}"
                )
        if offset_v is not None and abs(offset_v) > limits.max_offset_v:
            raise FgenLimitError(
                f"channel {channel}: offset_v = {offset_v:g} exceeds fgen.limits.max_offset_v = "
                f"{limits.max_offset_v:g} V"
            )

    # --- settings ------------------------------------------------------------------------------
    def set_channel(
        self,
        channel: int,
        *,
        freq_hz: float | None = None,
        amplitude_vpp: float | None = None,
        phase_deg: float | None = None,
        output: bool | None = None,
        waveform: str | None = None,
        offset_v: float | None = None,
    ) -> None:
        """Change the given settings of ``channel`` in one command line (limits checked first).

        ``amplitude_vpp`` and ``offset_v`` are real values at the amplifier input. Turning an output on
        is refused until this session has set the channel's amplitude (the unit may hold anything).
        """
        channel = self._check_channel(channel)
        freq_hz = None if freq_hz is None else _finite("freq_hz", freq_hz)
        amplitude_vpp = None if amplitude_vpp is None else _finite("amplitude_vpp", amplitude_vpp)
        phase_deg = None if phase_deg is None else _finite("phase_deg", phase_deg)
        offset_v = None if offset_v is None else _finite("offset_v", offset_v)
        self._check_limits(channel, freq_hz, amplitude_vpp, offset_v)
        if phase_deg is not None and not -360.0 <= phase_deg <= 360.0:
            raise FgenLimitError(f"channel {channel}: phase_deg = {phase_deg:g} is outside -360..360")
        if waveform is not None and waveform.upper() not in WAVEFORMS:
            raise FgenLimitError(
                f"channel {channel}: waveform = {waveform!r} is not one of {', '.join(WAVEFORMS)}"
            )
        current = self._settings[channel]
        if output and amplitude_vpp is None and current.amplitude_vpp is None:
            raise FgenLimitError(
                f"channel {channel}: set amplitude_vpp before turning the output on (the unit's own "
                "amplitude setting is unknown to this session)"
            )
        parts = [f"SETUPCH {channel}"]
        if waveform is not None:
            parts.append(f"WAVE {waveform.upper()}")
        if freq_hz is not None:
            parts.append(f"{self.fgen.commands.freq_mnemonic} {_num(freq_hz)}")
        if amplitude_vpp is not None:
            parts.append(f"AMPL {_num(amplitude_vpp / self._factor)}")
        if offset_v is not None:
            parts.append(f"DCOFFS {_num(offset_v / self._factor)}")
        if phase_deg is not None:
            parts.append(f"PHASE {_num(phase_deg)}")
        if output is not None:
            parts.append(f"OUTPUT {'ON' if output else 'OFF'}")
        if len(parts) == 1:
            return
        with self._lock:
            self._send(";".join(parts))
            updates = {
                "waveform": waveform and waveform.upper(),
                "freq_hz": freq_hz,
                "amplitude_vpp": amplitude_vpp,
                "offset_v": offset_v,
                "phase_deg": phase_deg,
                "output": output,
            }
            self._settings[channel] = replace(current, **{k: v for k, v in updates.items() if v is not None})

    def setting(self, channel: int) -> ChannelSetting:
        """What this session last commanded on ``channel``."""
        return self._settings[self._check_channel(channel)]

    def query_setting(self, channel: int, mnemonic: str) -> str:
        """Ask the unit for one setting of ``channel`` (``mnemonic?``; needs ``fgen.commands.readback``)."""
        channel = self._check_channel(channel)
        if not re.fullmatch(r"[A-Za-z]+", mnemonic):
            raise FgenError(f"mnemonic = {mnemonic!r}: letters only")
        return self._query(f"SETUPCH {channel};{mnemonic.upper()}?")

    # --- phase locking -------------------------------------------------------------------------
    def lock_phases(self, slaves: Iterable[int] | None = None) -> None:
        """Lock ``slaves`` (default: every other channel) to the master channel's phase.

        The master is ``fgen.commands.lock_master_channel`` (1 by default); a slave's ``PHASE`` is then
        relative to the master (positive advances it).
        """
        master = self.fgen.commands.lock_master_channel
        slave_list = [
            self._check_channel(c) for c in (slaves if slaves is not None else CHANNELS) if c != master
        ]
        parts = [f"SETUPCH {master}", "LOCKMODE MASTER"]
        for ch in slave_list:
            parts += [f"SETUPCH {ch}", "LOCKMODE SLAVE"]
        parts.append("LOCKSTAT ON")
        with self._lock:
            self._send(";".join(parts))
            self.locked = True

    def unlock_phases(self) -> None:
        """``LOCKSTAT OFF`` and every channel back to ``LOCKMODE INDEP``."""
        parts = ["LOCKSTAT OFF"]
        for ch in CHANNELS:
            parts += [f"SETUPCH {ch}", "LOCKMODE INDEP"]
        with self._lock:
            self._send(";".join(parts))
            self.locked = False

    # --- safety --------------------------------------------------------------------------------
    def outputs_off(self) -> None:
        """``OUTPUT OFF`` on every channel, each on its own line; raises only after trying all four."""
        failures: list[str] = []
        with self._lock:
            for ch in CHANNELS:
                try:
                    self._write(f"SETUPCH {ch};OUTPUT OFF")
                    self._settings[ch] = replace(self._settings[ch], output=False)
                except Exception as exc:  # best effort on every channel
                    failures.append(f"channel {ch}: {exc}")
            if self.report.error_register and not failures:
                try:
                    code = self._read_error_register("EER?")
                except Exception as exc:
                    failures.append(f"error register: {exc}")
                else:
                    if code:
                        failures.append(f"EER? = {code}")
        if failures:
            raise FgenError("TGA1244 outputs_off incomplete: " + "; ".join(failures))

    def confirm_outputs_off(self) -> bool:
        """Ask every channel ``OUTPUT?``; True only when all four answer OFF (False: off or unknown).

        The unit executes lines in order, so an answer also means the earlier ``OUTPUT OFF`` was run.
        """
        replies = [self._probe(f"SETUPCH {ch};OUTPUT?") for ch in CHANNELS]
        return all(reply is not None and reply.strip().upper() == "OFF" for reply in replies)


def _same_token(reply: str, expected: str) -> bool:
    """A read-back matches: same token, or the same number (``50`` vs ``50.0``), case-insensitive."""
    got = reply.strip().upper()
    want = expected.strip().upper()
    if got == want:
        return True
    try:
        return float(got) == float(want)
    except ValueError:
        return False
