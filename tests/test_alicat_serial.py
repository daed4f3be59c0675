"""The ASCII driver against the wire-level emulator over a real pty: dialects, multi-drop, faults."""

from __future__ import annotations

import pytest

from foundation.clock import ManualClock
from foundation.config import load_rig_text
from foundation.config.loader import default_sim_rig_path
from instruments.alicat import (
    AlicatGarbledError,
    AlicatMFC,
    AlicatRefusedError,
    AlicatRejectedError,
    AlicatTimeoutError,
    AlicatUnsupportedError,
    AlicatWrongUnitError,
)
from instruments.alicat.protocol import AlicatProtocol
from instruments.alicat.transport import SerialTransport
from instruments.protocols import MFC
from sim.alicat_serial import DIALECTS, AlicatBus, EmulatedUnit
from sim.rig_model import SimRig

METER = """
[mfc.meter]
role = "air"
port = "sim://alicat"
unit_id = "D"
full_scale_slpm = 100.0
gas = "Air"
controller = false
"""


@pytest.fixture
def model():
    rig = load_rig_text(default_sim_rig_path().read_text() + METER)
    return SimRig(rig, ManualClock())


@pytest.fixture
def bus(model):
    units = [
        EmulatedUnit("A", "air1", DIALECTS["10v20"]),
        EmulatedUnit("B", "air2", DIALECTS["10v20"], totalizer=True),
        EmulatedUnit("C", "fuel", DIALECTS["5v12"]),
        EmulatedUnit("D", "meter", DIALECTS["10v20"]),
    ]
    bus = AlicatBus(model, units).start()
    yield bus
    bus.close()


@pytest.fixture
def protocol(bus):
    transport = SerialTransport(bus.port)
    yield AlicatProtocol(transport, timeout_s=0.2, retries=1)
    transport.close()


def test_v10_unit_identity_units_and_setpoint(bus, protocol, model):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    assert isinstance(mfc, MFC)
    assert mfc.firmware == "10v20"
    assert mfc.units["mass_flow"] == "SLPM" and mfc.units["temperature"] == "C"
    assert mfc.model() == "MC-500SLPM-D"
    mfc.set_flow_slpm(313.5)
    assert b"ALS 313.5" in bus.commands  # modern form, with the unit's one decimal at 500 SLPM
    model.clock.advance(5.0)
    reading = mfc.read()
    assert reading.setpoint == 313.5 and reading.mass_flow_slpm == pytest.approx(313.5, abs=1.0)
    assert reading.gas == "Air" and reading.status == frozenset()


def test_legacy_5v12_never_gets_an_l_command(bus, protocol, model):
    mfc = AlicatMFC(protocol, "C", full_scale_slpm=50.0)
    assert mfc.firmware == "5v12"
    mfc.set_flow_slpm(24.96)
    mfc.set_gas("C2H4")
    mfc.hold()
    mfc.cancel_hold()
    sent = [c for c in bus.commands if c.startswith(b"C")]
    assert b"CS 24.96" in sent and b"CG 15" in sent
    assert not any(c[1:2] == b"L" for c in sent)
    assert mfc.read().setpoint == 24.96
    with pytest.raises(AlicatUnsupportedError, match="lock display"):
        mfc._query("LS 1")


def test_emulated_legacy_unit_locks_on_an_l_command(bus, protocol):
    """The emulator does what the manual warns of; the driver parses the locked frame correctly."""
    protocol.query("C", "LS 12")
    mfc = AlicatMFC(protocol, "C", full_scale_slpm=50.0)
    reading = mfc.read()
    assert "LCK" in reading.status and reading.gas == "C2H4"
    protocol.query("C", "U")
    assert "LCK" not in mfc.read().status


def test_multi_drop_units_answer_for_themselves(bus, protocol, model):
    units = {
        uid: AlicatMFC(protocol, uid, full_scale_slpm=fs) for uid, fs in (("A", 500), ("B", 100), ("C", 50))
    }
    units["A"].set_flow_slpm(300.0)
    units["B"].set_flow_slpm(60.0)
    model.clock.advance(5.0)
    flows = {uid: round(m.read().mass_flow_slpm) for uid, m in units.items()}
    assert flows == {"A": 300, "B": 60, "C": 0}
    assert units["B"].read().totalizer is not None


def test_meter(bus, protocol):
    meter = AlicatMFC(protocol, "D", controller=False, full_scale_slpm=100.0)
    assert meter.read().setpoint is None
    with pytest.raises(AlicatUnsupportedError, match="meter"):
        meter.set_flow_slpm(1.0)


def test_meters_and_controllers_told_apart_by_the_driver(bus, protocol):
    """No controller flag given: the model number of ??M* decides (V10 and 5v12 alike)."""
    meter = AlicatMFC(protocol, "D")
    assert meter.controller is False and meter.read().setpoint is None
    assert meter.identity()["verified"] == {"kind_from": "model M-100SLPM-D"}
    assert meter.identity()["model"] == "M-100SLPM-D" and meter.identity()["ve"].startswith("D   10v20")
    legacy = AlicatMFC(protocol, "C")
    assert legacy.controller is True and legacy.read().setpoint is not None
    assert legacy.identity()["firmware"] == "5v12"


def test_a_configured_kind_contradicting_the_model_is_refused(bus, protocol):
    with pytest.raises(AlicatRefusedError, match="configured as a controller but the unit is a meter"):
        AlicatMFC(protocol, "D", controller=True)
    assert AlicatMFC(protocol, "A", controller=True).identity()["verified"] == {
        "kind_from": "model MC-500SLPM-D"
    }


@pytest.mark.parametrize(
    ("model", "controller"),
    [
        ("MC-500SCCM-D", True),
        ("MCR-1000SLPM-D", True),
        ("LC-10CCM-D", True),
        ("PC-15PSIA-D", True),
        ("M-100SLPM-D", False),
        ("MS-50SLPM-D", False),
        ("MW-10SLPM-D", False),
        ("unknown", None),
    ],
)
def test_controller_from_model(model, controller):
    from instruments.alicat.frame import controller_from_model

    assert controller_from_model(model) is controller


def test_controller_from_frame_only_where_unambiguous():
    from instruments.alicat.frame import controller_from_frame

    assert controller_from_frame("A +014.62 +021.89 +000.00 +000.00 Air", "A") is False
    assert controller_from_frame("A +014.62 +021.89 +000.00 +000.00 +010.00 +0001234.5 Air", "A") is True
    assert controller_from_frame("A +014.62 +021.89 +000.00 +000.00 +010.00 Air", "A") is None


def test_gas_select_modern(bus, protocol, model):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    mfc.set_gas("N2")
    assert b"AGS 8" in bus.commands and mfc.read().gas == "N2"
    with pytest.raises(AlicatRefusedError, match="unknown gas"):
        mfc.set_gas("Kryptonite")


def test_valve_hold_close_cancel(bus, protocol, model):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    mfc.set_flow_slpm(200.0)
    model.clock.advance(5.0)
    mfc.close_valve()
    model.clock.advance(5.0)
    reading = mfc.read()
    assert "HLD" in reading.status and reading.mass_flow_slpm == pytest.approx(0.0, abs=1.0)
    mfc.cancel_hold()
    model.clock.advance(5.0)
    assert mfc.read().mass_flow_slpm == pytest.approx(200.0, abs=1.0)


def test_tare_refused_with_gas_flowing(bus, protocol, model):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    mfc.tare()  # no flow: allowed
    mfc.set_flow_slpm(100.0)
    model.clock.advance(5.0)
    before = len(bus.commands)
    with pytest.raises(AlicatRefusedError, match="tare needs zero flow"):
        mfc.tare()
    assert b"AT" not in bus.commands[before:]


def test_setpoint_range_refused_before_sending(bus, protocol):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    before = len(bus.commands)
    for bad in (-1.0, 500.1, float("nan")):
        with pytest.raises(AlicatRefusedError, match="outside 0..500"):
            mfc.set_flow_slpm(bad)
    assert bus.commands[before:] == []


def test_silence_times_out_naming_unit_and_command(bus, protocol):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    bus.inject("A", "silence", count=None)
    with pytest.raises(AlicatTimeoutError, match=r"unit A poll: no reply in 0.2 s after 2 attempts"):
        mfc.read()


def test_absent_unit_fails_on_connect(bus, protocol):
    with pytest.raises(AlicatTimeoutError, match="unit Q"):
        AlicatMFC(protocol, "Q")


@pytest.mark.parametrize("fault", ["silence", "garbled", "foreign", "nul"])
def test_one_bad_reply_is_retried(bus, protocol, fault):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    bus.inject("A", fault, count=1)
    assert mfc.read().gas == "Air"


def test_persistent_garbage_raises_garbled(bus, protocol):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    bus.inject("A", "garbled", count=None)
    with pytest.raises(AlicatGarbledError, match="unit A"):
        mfc.read()
    bus.clear_faults()
    assert mfc.read().unit == "A"  # the stream recovers: leftovers are drained


def test_reply_from_another_unit_is_never_ours(bus, protocol):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    bus.inject("A", "foreign", count=None)
    with pytest.raises(AlicatWrongUnitError, match="other units"):
        mfc.read()


def test_rejection_is_not_retried(bus, protocol):
    mfc = AlicatMFC(protocol, "C", full_scale_slpm=50.0)  # 5v12 sends a blank line before '?'
    bus.inject("C", "reject", count=1)
    before = len(bus.commands)
    with pytest.raises(AlicatRejectedError, match=r"unit C command 'S 10.00'"):
        mfc.set_flow_slpm(10.0)
    assert bus.commands[before:] == [b"CS 10.00"]


def test_slow_reply_within_and_beyond_the_timeout(bus, protocol):
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    bus.inject("A", "slow", count=1, slow_reply_s=0.1)
    assert mfc.read().unit == "A"
    bus.inject("A", "slow", count=1, slow_reply_s=0.3)
    assert mfc.read().unit == "A"  # the retry gets a fresh reply ...
    assert protocol.transport.discarded_bytes > 0  # ... and the late one was discarded
    bus.inject("A", "slow", count=None, slow_reply_s=0.3)
    with pytest.raises(AlicatTimeoutError, match="no reply in 0.2 s after 2 attempts"):
        mfc.read()


def test_unanswered_ve_falls_back_to_legacy_commands(bus, protocol):
    bus.inject("A", "reject", count=None)
    with pytest.raises(AlicatRejectedError):
        AlicatMFC(protocol, "A")
    bus.clear_faults()
    bus.units["A"].faults.extend([None, "reject"])  # the poll answers, VE is rejected
    mfc = AlicatMFC(protocol, "A", full_scale_slpm=500.0)
    assert mfc.firmware == "unknown"
    mfc.set_flow_slpm(10.0)
    assert bus.commands[-1] == b"AS 10.0"


def test_threads_polling_different_units_never_mix_replies(bus, protocol):
    import threading

    units = {uid: AlicatMFC(protocol, uid, full_scale_slpm=50.0) for uid in "ABC"}
    errors: list[BaseException] = []
    seen: dict[str, set[str]] = {uid: set() for uid in units}

    def poll(uid: str) -> None:
        try:
            for _ in range(40):
                seen[uid].add(units[uid].read().unit)
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=poll, args=(uid,)) for uid in units]
    for t in threads:
        t.start()
    for t in threads:
        t.join(20.0)
    assert errors == [] and seen == {"A": {"A"}, "B": {"B"}, "C": {"C"}}


def test_units_on_one_port_share_one_transport(bus):
    from foundation.config import default_sim_rig
    from instruments.alicat.errors import AlicatError
    from instruments.alicat.factory import open_mfc

    rig = default_sim_rig()
    air = open_mfc("air1", rig.mfc["air1"].model_copy(update={"port": bus.port}))
    fuel = open_mfc("fuel", rig.mfc["fuel"].model_copy(update={"port": bus.port}))
    assert air.protocol.transport is fuel.protocol.transport
    with pytest.raises(AlicatError, match="cannot open serial port"):
        SerialTransport(bus.port)  # exclusive: a second opener of the port is refused
    air.close()
    assert fuel.read().unit == "C"  # still open for the other unit
    fuel.close()
    SerialTransport(bus.port).close()  # released with its last user
