"""The TGA1244 driver against the wire-level emulator on a pty, through pyvisa-py."""

from __future__ import annotations

import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from foundation.config.forcing import Fgen, FgenCommands, FgenLimits
from instruments.protocols import Forcing
from instruments.tga1244 import TGA1244, FgenError, FgenLimitError, FgenNoReplyError, FgenRejectedError
from sim.tga1244 import ERR_OUT_OF_RANGE, ERR_UNKNOWN_COMMAND, TGA1244Emulator

FAST = {"probe_timeout_s": 0.3, "timeout_s": 1.0}  # real seconds; generous for a loaded machine


@pytest.fixture
def emulator():
    with TGA1244Emulator() as emu:
        yield emu


@pytest.fixture
def fgen(emulator):
    device = TGA1244.open(Fgen(**FAST), emulator.resource_name)
    emulator.clear_log()
    yield device
    device.close()


def settle(emu: TGA1244Emulator, count: int, timeout_s: float = 2.0) -> list[bytes]:
    """Wait until the emulator has taken ``count`` lines (set lines get no reply to wait on)."""
    deadline = time.monotonic() + timeout_s
    while len(emu.received) < count and time.monotonic() < deadline:
        time.sleep(0.005)
    return emu.received


def test_connect_sets_and_verifies_load_and_unit():
    with TGA1244Emulator() as emu:
        with TGA1244.open(Fgen(**FAST), emu.resource_name) as device:
            assert device.verified
            assert device.report.identity.startswith("THURLBY THANDAR, TGA1244")
            assert device.amplitude_limit_vpp == 2.0
            assert isinstance(device, Forcing)
        expected = [b"*IDN?\n", b"EER?\n", b"QER?\n"]
        for ch in (1, 2, 3, 4):
            expected += [f"SETUPCH {ch};ZLOAD OPEN\n".encode(), b"EER?\n"]
        for ch in (1, 2, 3, 4):
            expected += [f"SETUPCH {ch};AMPUNIT VPP\n".encode(), b"EER?\n"]
        for ch in (1, 2, 3, 4):
            expected += [f"SETUPCH {ch};ZLOAD?\n".encode(), f"SETUPCH {ch};AMPUNIT?\n".encode()]
        assert emu.received == expected
        assert all(out.amplitude_vpp == 1.0 for out in emu.outputs().values())  # OPEN: setting == real


def test_set_channel_exact_bytes_and_state(fgen, emulator):
    fgen.set_channel(3, freq_hz=955.0, amplitude_vpp=1.25, phase_deg=-90.0, output=True)
    assert emulator.received == [b"SETUPCH 3;WAVFREQ 955;AMPL 1.25;PHASE -90;OUTPUT ON\n", b"EER?\n"]
    out = emulator.outputs()[3]
    assert (out.freq_hz, out.amplitude_vpp, out.phase_deg, out.output_on) == (955.0, 1.25, -90.0, True)
    assert float(fgen.query_setting(3, "WAVFREQ")) == 955.0
    assert fgen.query_setting(3, "output") == "ON"
    assert fgen.setting(3).amplitude_vpp == 1.25
    assert not emulator.outputs()[1].output_on


def test_waveform_and_offset(emulator):
    fgen = TGA1244.open(Fgen(**FAST, limits=FgenLimits(max_offset_v=0.5)), emulator.resource_name)
    fgen.set_channel(1, waveform="square", offset_v=0.25)
    out = emulator.outputs()[1]
    assert (out.waveform, out.offset_v) == ("SQUARE", 0.25)
    with pytest.raises(FgenLimitError, match="max_offset_v"):
        fgen.set_channel(1, offset_v=0.6)
    fgen.close()


def test_fifty_ohm_setting_halves_the_command(emulator):
    """With ZLOAD 50 the unit doubles into high-Z: the driver sends half, the amplifier sees the request."""
    device = TGA1244.open(Fgen(**FAST, load="50"), emulator.resource_name)
    assert device.verified
    emulator.clear_log()
    device.set_channel(1, amplitude_vpp=1.6)
    assert emulator.received[0] == b"SETUPCH 1;AMPL 0.8\n"
    assert emulator.outputs()[1].amplitude_vpp == pytest.approx(1.6)
    device.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"amplitude_vpp": 2.5}, r"channel 2: amplitude_vpp = 2.5 .* 0..2 Vpp .*max_amplitude_vpp"),
        ({"freq_hz": 6000.0}, r"channel 2: freq_hz = 6000 is outside fgen.limits 10..5000 Hz"),
        ({"freq_hz": float("nan")}, r"freq_hz = nan"),
        ({"phase_deg": 400.0}, r"phase_deg = 400"),
        ({"output": True}, r"set amplitude_vpp before turning the output on"),
    ],
)
def test_limits_refused_before_sending(fgen, emulator, kwargs, match):
    with pytest.raises(FgenLimitError, match=match):
        fgen.set_channel(2, freq_hz=kwargs.pop("freq_hz", None), **kwargs)
    time.sleep(0.05)
    assert emulator.received == []


def test_bad_channel_refused(fgen, emulator):
    with pytest.raises(FgenLimitError, match="channel = 5"):
        fgen.set_channel(5, amplitude_vpp=1.0)
    assert emulator.received == []


def test_out_of_range_value_rejected_by_instrument(fgen, emulator):
    """0.001 Vpp is inside our limits but under the unit's 2 mV minimum: EER? reports it."""
    with pytest.raises(FgenRejectedError) as info:
        fgen.set_channel(1, amplitude_vpp=0.001)
    assert info.value.code == ERR_OUT_OF_RANGE
    assert "AMPL 0.001" in info.value.command
    assert emulator.outputs()[1].amplitude_vpp == 1.0  # unchanged
    assert fgen.setting(1).amplitude_vpp is None  # the record is not updated after a rejection


def test_wrong_mnemonic_rejected(emulator):
    """A unit that does not know the configured frequency mnemonic (FREQ: other Aim-TTI models)."""
    device = TGA1244.open(Fgen(**FAST, commands=FgenCommands(freq_mnemonic="FREQ")), emulator.resource_name)
    with pytest.raises(FgenRejectedError, match=r"FREQ 955.*EER\? = 100") as info:
        device.set_channel(1, freq_hz=955.0)
    assert info.value.code == ERR_UNKNOWN_COMMAND
    with pytest.raises(FgenNoReplyError, match="BOGUS"):
        device.query_setting(1, "BOGUS")
    device.close()


def test_channel_selection_is_explicit(fgen, emulator):
    fgen.set_channel(3, amplitude_vpp=0.3)
    fgen.set_channel(1, amplitude_vpp=0.1)
    fgen._resource.write("SETUPCH 4")  # someone else moved the selection (front panel, another script)
    fgen.set_channel(3, amplitude_vpp=0.33)
    fgen.set_channel(2, amplitude_vpp=0.2)
    settle(emulator, 9)
    outputs = emulator.outputs()
    assert [outputs[ch].amplitude_vpp for ch in (1, 2, 3, 4)] == [0.1, 0.2, 0.33, 1.0]


def test_phase_locking(fgen, emulator):
    fgen.set_channel(1, freq_hz=955.0)
    fgen.set_channel(2, freq_hz=500.0, phase_deg=90.0)
    fgen.lock_phases()
    outputs = emulator.outputs()
    assert outputs[1].lock_mode == "MASTER"
    assert all(outputs[ch].lock_mode == "SLAVE" and outputs[ch].locked for ch in (2, 3, 4))
    assert outputs[2].freq_hz == 955.0  # a locked slave runs at the master's frequency
    assert outputs[2].phase_deg == 90.0
    assert fgen.query_setting(1, "LOCKSTAT") == "ON"
    fgen.unlock_phases()
    assert not any(out.locked for out in emulator.outputs().values())
    assert emulator.outputs()[2].freq_hz == 500.0


def test_lockstat_without_master_is_rejected(emulator):
    device = TGA1244.open(Fgen(**FAST), emulator.resource_name)
    with pytest.raises(FgenRejectedError, match="LOCKSTAT ON"):
        device._send("LOCKSTAT ON")
    device.close()


def test_outputs_off(fgen, emulator):
    for ch in (1, 2, 3, 4):
        fgen.set_channel(ch, amplitude_vpp=0.5, output=True)
    assert all(out.output_on for out in emulator.outputs().values())
    fgen.outputs_off()
    assert not any(out.output_on for out in emulator.outputs().values())
    assert emulator.received[-5:] == [f"SETUPCH {ch};OUTPUT OFF\n".encode() for ch in (1, 2, 3, 4)] + [
        b"EER?\n"
    ]


class _BrokenChannel2:
    """The real resource, except that any line for channel 2 fails (a flaky link)."""

    def __init__(self, resource):
        self._resource = resource
        self.timeout = resource.timeout

    def write(self, line: str) -> None:
        if line.startswith("SETUPCH 2"):
            raise OSError("write failed")
        self._resource.write(line)

    def read(self) -> str:
        return self._resource.read()

    def close(self) -> None:
        self._resource.close()


def test_outputs_off_tries_every_channel(fgen, emulator):
    for ch in (1, 2, 3, 4):
        fgen.set_channel(ch, amplitude_vpp=0.5, output=True)
    flaky = TGA1244(_BrokenChannel2(fgen._resource), fgen.fgen)
    with pytest.raises(FgenError, match="channel 2: .*write failed"):
        flaky.outputs_off()
    settle(emulator, 11)
    outputs = emulator.outputs()
    assert [outputs[ch].output_on for ch in (1, 2, 3, 4)] == [False, True, False, False]


def test_unverified_settings_cap_the_amplitude():
    with TGA1244Emulator(readback=False) as emu:
        device = TGA1244.open(Fgen(**FAST), emu.resource_name)
        assert not device.verified
        assert device.amplitude_limit_vpp == 0.5
        emu.clear_log()
        with pytest.raises(FgenLimitError, match="unverified_amplitude_vpp"):
            device.set_channel(1, amplitude_vpp=0.6)
        assert emu.received == []
        device.set_channel(1, amplitude_vpp=0.4)
        assert emu.outputs()[1].amplitude_vpp == 0.4
        device.outputs_off()
        assert not device.confirm_outputs_off()  # OUTPUT? unanswered: off cannot be confirmed
        device.close()


def test_unit_without_ampunit_stays_unverified():
    with TGA1244Emulator(ampunit=False) as emu:
        device = TGA1244.open(Fgen(**FAST), emu.resource_name)
        assert not device.report.ampunit_set
        assert not device.verified
        device.close()


def test_unit_without_error_queries_degrades_gracefully():
    with TGA1244Emulator(error_queries=False) as emu:
        device = TGA1244.open(Fgen(**FAST), emu.resource_name)
        assert device.report.identity is None
        assert not device.report.error_register
        assert device.verified  # the read-backs still answer
        device.set_channel(1, amplitude_vpp=1.0)
        assert b"EER?\n" not in emu.received[-1:]
        device.close()


def test_xon_xoff_keeps_a_slow_unit_from_losing_bytes():
    """Set lines without replies, faster than the unit runs them: the queue sends XOFF, nothing is lost."""
    with TGA1244Emulator(error_queries=False, command_time_s=0.002) as emu:
        device = TGA1244.open(Fgen(**FAST), emu.resource_name)
        start = len(emu.received)
        for i in range(40):
            device.set_channel(1 + i % 4, freq_hz=100.0 + i, amplitude_vpp=0.01 * (i + 1), phase_deg=i)
        settle(emu, start + 40, timeout_s=5.0)
        assert emu.xoff_sent > 0
        assert emu.bytes_lost == 0
        assert len(emu.received) == start + 40, emu.received[start:]
        outputs = emu.outputs()
        assert [outputs[ch].freq_hz for ch in (1, 2, 3, 4)] == [136.0, 137.0, 138.0, 139.0]
        device.close()


def test_observer_sees_speaker_drives(emulator):
    seen = []
    emulator.subscribe(seen.append)
    device = TGA1244.open(Fgen(**FAST), emulator.resource_name)
    device.set_channel(4, amplitude_vpp=0.7, output=True)
    assert seen[-1][4].amplitude_vpp == 0.7 and seen[-1][4].output_on
    device.close()


def test_host_without_flow_control_overflows_the_queue():
    """The same burst from a host that ignores XOFF loses bytes: the emulator's queue is really 256 bytes."""
    import serial

    with TGA1244Emulator(error_queries=False, command_time_s=0.002) as emu:
        port = serial.Serial(emu.port, 9600, xonxoff=False, timeout=1.0)
        port.write(b"".join(f"SETUPCH {1 + i % 4};PHASE {i}\n".encode() for i in range(60)))
        time.sleep(0.5)
        port.close()
        assert emu.bytes_lost > 0


def test_driver_turns_on_xon_xoff_and_serial_settings(emulator):
    device = TGA1244.open(Fgen(**FAST), emulator.resource_name)
    assert emulator.host_honours_xoff
    assert device._resource.baud_rate == 9600
    device.close()


def test_gpib_resource_gets_no_serial_settings(mocker):
    manager = mocker.patch("pyvisa.ResourceManager")
    TGA1244.open(Fgen(), "GPIB0::5::INSTR", configure=False)
    manager.assert_called_once_with("@py")
    manager.return_value.open_resource.assert_called_once_with(
        "GPIB0::5::INSTR", write_termination="\n", read_termination="\r\n", timeout=2000
    )


@pytest.mark.parametrize(
    "line", [b"wavfreq 955\n", b"  WAVFREQ   955  \n", b"WaVfReQ955\n", b"SETUPCH1 ; WAVFREQ 9 55\n"]
)
def test_emulator_ignores_case_and_white_space(emulator, line):
    import serial

    with serial.Serial(emulator.port, 9600, xonxoff=True, timeout=1.0) as port:
        port.write(line + b"EER?\n")
        assert port.readline() == b"0\r\n"
    assert emulator.outputs()[1].freq_hz == 955.0


def test_emulator_rejects_white_space_inside_a_mnemonic(emulator):
    import serial

    with serial.Serial(emulator.port, 9600, xonxoff=True, timeout=1.0) as port:
        port.write(b"WAV FREQ 955\nEER?\n")
        assert port.readline() == f"{ERR_UNKNOWN_COMMAND}\r\n".encode()
    assert emulator.outputs()[1].freq_hz == 1000.0


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(
        st.tuples(
            st.integers(1, 4),
            st.one_of(st.none(), st.floats(10.0, 5000.0)),
            st.one_of(st.none(), st.floats(0.01, 2.0)),
            st.one_of(st.none(), st.floats(-360.0, 360.0)),
        ),
        min_size=1,
        max_size=8,
    )
)
def test_any_sequence_of_settings_lands_on_the_right_channels(fgen, emulator, operations):
    for channel, freq_hz, amplitude_vpp, phase_deg in operations:
        fgen.set_channel(channel, freq_hz=freq_hz, amplitude_vpp=amplitude_vpp, phase_deg=phase_deg)
    outputs = emulator.outputs()
    for channel in (1, 2, 3, 4):
        record = fgen.setting(channel)
        if record.freq_hz is not None:
            assert outputs[channel].freq_hz == pytest.approx(record.freq_hz, rel=1e-6)
        if record.amplitude_vpp is not None:
            assert outputs[channel].amplitude_vpp == pytest.approx(record.amplitude_vpp, rel=1e-6)
        if record.phase_deg is not None:
            assert outputs[channel].phase_deg == pytest.approx(record.phase_deg, rel=1e-6, abs=1e-6)
