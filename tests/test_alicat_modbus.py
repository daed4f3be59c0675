"""The Modbus driver against the pymodbus TCP server on loopback with the Alicat register map."""

from __future__ import annotations

import pytest
from pymodbus.client import ModbusTcpClient

from foundation.clock import ManualClock
from instruments.alicat import AlicatModbusMFC, AlicatRefusedError, AlicatRejectedError
from instruments.alicat.modbus import MAP_EDITION
from sim.alicat_modbus import AlicatModbusServer, ModbusUnit, float_registers, registers_float
from sim.rig_model import FlowChannel, SimRig


@pytest.fixture(scope="module")
def served():
    from foundation.config import default_sim_rig

    model = SimRig(default_sim_rig(), ManualClock())
    model.flows["meter"] = FlowChannel(name="meter", gas="C2H4", full_scale_slpm=50.0, controller=False)
    units = [ModbusUnit(1, "air1"), ModbusUnit(3, "fuel"), ModbusUnit(5, "meter")]
    server = AlicatModbusServer(model, units).start()
    yield model, server
    server.close()


@pytest.fixture
def air(served):
    model, server = served
    mfc = AlicatModbusMFC.tcp(*server.address, device_id=1, full_scale_slpm=500.0)
    yield mfc
    mfc.cancel_hold()
    mfc.set_flow_slpm(0.0)
    mfc.close()


def test_float_packing_is_big_endian_high_word_first():
    assert float_registers(1.0) == [0x3F80, 0x0000]
    assert registers_float([0x41C8, 0x0000]) == 25.0


def test_setpoint_and_reading(served, air):
    from instruments.protocols import MFC

    assert isinstance(air, MFC)
    model, _ = served
    air.set_flow_slpm(313.5)
    model.clock.advance(5.0)
    reading = air.read()
    assert reading.setpoint == pytest.approx(313.5)
    assert reading.mass_flow_slpm == pytest.approx(313.5, abs=1.0)
    assert reading.gas == "Air" and reading.pressure > 14.0 and reading.units["mass_flow"] == "SLPM"


def test_registers_on_the_wire(served, air):
    """The setpoint written at 1010-1011 reads back from the statistic 1211-1212 (PDU 1210); 1010 itself
    is write-only as in the 2017 map, so the emulator refuses to read it (illegal data address)."""
    _, server = served
    air.set_flow_slpm(25.0)
    host, port = server.address
    client = ModbusTcpClient(host, port=port)
    client.connect()
    try:
        assert client.read_holding_registers(1210, count=2, device_id=1).registers == [0x41C8, 0x0000]
        assert client.read_holding_registers(1199, count=1, device_id=1).registers == [0]  # gas 0 = Air
        refused = client.read_holding_registers(1009, count=2, device_id=1)
        assert refused.isError() and refused.exception_code == 2
        meter_setpoint = client.read_holding_registers(1210, count=2, device_id=5)
        assert meter_setpoint.isError() and meter_setpoint.exception_code == 2
    finally:
        client.close()


def test_construction_reads_only_the_gas_register(served, mocker):
    """Opening a unit is identification only: one read of register 1200, nothing of 1010 or the data."""
    _, server = served
    host, port = server.address
    client = ModbusTcpClient(host, port=port, timeout=1.0, retries=1)
    spy = mocker.spy(client, "read_holding_registers")
    mfc = AlicatModbusMFC(client, 3)
    try:
        assert [c.args for c in spy.call_args_list] == [(1199,)]
        assert spy.call_args.kwargs == {"count": 1, "device_id": 3}
        assert mfc.identity()["register_map"] == MAP_EDITION
    finally:
        mfc.close()


def test_a_meter_reads_without_the_setpoint_block_and_a_failed_read_names_the_manual(served):
    """A meter's map ends at 1210: read as a meter it works; read as a controller the refused read
    names the registers and the manual's edition."""
    _, server = served
    for controller in (False, True):
        unit = AlicatModbusMFC.tcp(*server.address, device_id=5, controller=controller)
        try:
            if controller:
                with pytest.raises(AlicatRejectedError, match=r"registers 1200-1212, " + MAP_EDITION):
                    unit.read()
            else:
                reading = unit.read()
                assert reading.setpoint is None and reading.gas == "C2H4"
        finally:
            unit.close()


def test_valve_hold_and_gas(served, air):
    air.hold()
    assert "HLD" in air.read().status
    air.cancel_hold()
    assert "HLD" not in air.read().status
    air.set_gas("N2")
    assert air.read().gas == "N2"
    air.set_gas("Air")


def test_errors(served, air):
    with pytest.raises(AlicatRefusedError, match=r"gas index 77: allowed 0..19"):
        air.set_gas(77)  # refused before sending
    with pytest.raises(AlicatRejectedError, match="invalid setting"):
        air._command(1, 77, "gas 77")  # the unit's own answer
    with pytest.raises(AlicatRejectedError, match="invalid command"):
        air._command(99, 0, "command 99")
    with pytest.raises(AlicatRefusedError, match="outside 0..500"):
        air.set_flow_slpm(600.0)


def test_devices_are_separate(served):
    _, server = served
    fuel = AlicatModbusMFC.tcp(*server.address, device_id=3, full_scale_slpm=50.0)
    try:
        fuel.set_flow_slpm(10.0)
        assert fuel.read().gas == "C2H4" and fuel.read().setpoint == pytest.approx(10.0)
    finally:
        fuel.set_flow_slpm(0.0)
        fuel.close()


def test_modbus_rtu_through_the_rig_config(sim_rig):
    """A ``modbus_rtu`` unit on a simulated serial line, opened by the factory like a real one."""
    from foundation.clock import ScaledClock
    from foundation.config import load_rig_text
    from foundation.config.loader import default_sim_rig_path
    from instruments.alicat.factory import open_mfc
    from sim.serve import running_sim_rig

    text = (
        default_sim_rig_path()
        .read_text()
        .replace(
            'transport = "serial"\nport = "sim://alicat"\nunit_id = "C"',
            'transport = "modbus_rtu"\nport = "sim://alicat-rtu"\ndevice_id = 5\nunit_id = "C"',
        )
    )
    with running_sim_rig(load_rig_text(text), ScaledClock(20.0)) as (live, model):
        assert live.mfc["fuel"].port.startswith("/dev/")
        fuel = open_mfc("fuel", live.mfc["fuel"])
        try:
            fuel.set_flow_slpm(12.5)
            reading = fuel.read()
            assert reading.setpoint == pytest.approx(12.5) and reading.gas == "C2H4"
            assert model.flows["fuel"].setpoint_slpm == pytest.approx(12.5)
        finally:
            fuel.close()
