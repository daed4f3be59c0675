"""The simulated DAQ end to end: SimLinkDaq -> loopback simlink -> SimDaq sampling a source."""

from __future__ import annotations

import numpy as np
import pytest

from foundation.clock import ManualClock
from foundation.simlink import SimLinkServer
from instruments.daq import DaqError, DaqOverrunError, DaqTimeoutError
from instruments.daq.simlink_backend import SimLinkDaq
from instruments.protocols import PressureDaq
from sim.daq import SimDaq, coerce_rate_hz

FREQ_HZ = 955.0


def source(t_s: np.ndarray) -> dict[str, np.ndarray]:
    return {"ai0": np.sin(2 * np.pi * FREQ_HZ * t_s), "ai1": np.full(t_s.shape, 7.0)}


@pytest.fixture(scope="module")
def server():
    server = SimLinkServer().start()  # shutting a server down takes its 0.5 s poll: share one
    yield server
    server.close()


@pytest.fixture
def rig(server):
    clock = ManualClock(start_s=100.0)
    lines = []
    device = SimDaq(
        clock,
        source,
        filter_delay_samples=38.4,
        buffer_s=2.0,
        on_line=lambda line, value, t: lines.append((line, value)),
    )
    device.register(server)  # replaces the previous test's device
    daq = SimLinkDaq.connect(*server.address)
    yield device, daq, lines
    daq.close()


def test_rate_coercion_rule():
    assert coerce_rate_hz(51200.0) == 51200.0
    assert coerce_rate_hz(25000.0) == 25600.0
    assert coerce_rate_hz(10.0) == pytest.approx(51200.0 / 31)
    assert coerce_rate_hz(1e6) == 51200.0


def test_finite_read_samples_the_source_with_the_filter_delay(rig):
    device, daq, _ = rig
    assert isinstance(daq, PressureDaq)
    timing = daq.configure(["ai0", "ai1", "ai3"], 25000.0, samples_per_channel=2048)
    assert timing.sample_rate_hz == 25600.0
    assert timing.filter_delay_samples == pytest.approx(38.4)
    daq.start()
    first = daq.read(1024, timeout_s=2.0)
    second = daq.read(1024, timeout_s=2.0)
    trigger = device.status()["trigger_time_s"]
    assert trigger == 100.0
    data = np.concatenate([first, second], axis=1)
    assert data.shape == (3, 2048) and data.dtype == np.float64
    expected = np.sin(2 * np.pi * FREQ_HZ * timing.sample_times_s(0, 2048, trigger))
    np.testing.assert_allclose(data[0], expected, atol=1e-12)
    # without the delay correction the phase would be off by 2 pi f 38.4 / 25600 = 516 degrees
    assert not np.allclose(
        data[0], np.sin(2 * np.pi * FREQ_HZ * (trigger + np.arange(2048) / 25600.0)), atol=0.1
    )
    assert np.all(data[1] == 5.0)  # 7 V clips at the +-5 V range
    assert np.all(data[2] == 0.0)  # a channel the source does not drive
    with pytest.raises(DaqError, match="beyond 2048"):
        daq.read(1)


def test_start_trigger_from_a_counter_pulse(rig):
    device, daq, _ = rig
    daq.configure(["ai0"], 51200.0, samples_per_channel=512, start_trigger="/SimDAQ/PFI0")
    daq.start()
    with pytest.raises(DaqTimeoutError, match="-200284"):
        daq.read(512, timeout_s=0.2)  # armed, but the trigger never came
    device.clock.advance(1.0)
    daq.pulse("ctr0", high_time_s=1e-3, terminal="/SimDAQ/PFI0")
    assert device.status()["trigger_time_s"] is not None
    assert daq.read(512, timeout_s=2.0).shape == (1, 512)


def test_continuous_read_too_late_is_an_overrun(rig):
    device, daq, _ = rig
    daq.configure(["ai0"], 51200.0)
    daq.start()
    daq.read(5120)
    device.clock.advance(5.0)  # more than the 2 s buffer behind
    with pytest.raises(DaqOverrunError, match="-200279") as info:
        daq.read(5120)
    assert info.value.code == -200279


def test_injected_fifo_overflow(rig):
    device, daq, _ = rig
    daq.configure(["ai0"], 51200.0)
    daq.start()
    device.inject_fifo_overflow()
    with pytest.raises(DaqOverrunError, match="FIFO") as info:
        daq.read(100)
    assert info.value.code == -200361


def test_digital_line_reaches_the_rig(rig):
    device, daq, lines = rig
    line = daq.digital_line("SimDAQ/port0/line0")
    line.write(True)
    line.write(False)
    assert lines == [("SimDAQ/port0/line0", True), ("SimDAQ/port0/line0", False)]
    assert device.lines == {"SimDAQ/port0/line0": False}


def test_read_before_configure_and_start(rig):
    _, daq, _ = rig
    with pytest.raises(DaqError, match="configure"):
        daq.read(10)
    daq.configure(["ai0"], 51200.0)
    with pytest.raises(DaqError, match="before start"):
        daq.read(10)


def test_open_daq_from_the_rig_config(server, sim_rig):
    from instruments.daq import open_daq

    SimDaq.from_config(sim_rig.daq, ManualClock(), source).register(server)
    with pytest.raises(DaqError, match="sim://daq"):
        open_daq(sim_rig.daq)
    host, port = server.address
    daq = open_daq(sim_rig.daq.model_copy(update={"endpoint": f"{host}:{port}"}))
    assert daq.configure(["ai0"], sim_rig.daq.sample_rate_hz).filter_delay_samples == pytest.approx(38.4)
    daq.close()
