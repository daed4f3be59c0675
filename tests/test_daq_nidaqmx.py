"""The NI-DAQmx backend: the exact nidaqmx calls, checked with pytest-mock (NI's driver cannot run here)."""

from __future__ import annotations

import sys
import types
from unittest.mock import create_autospec

import nidaqmx as nidaqmx_package
import nidaqmx.stream_readers as stream_readers
import numpy as np
import pytest
from nidaqmx.constants import AcquisitionType, DigitalWidthUnits, Edge
from nidaqmx.task import InStream, Timing
from nidaqmx.task.channels import AIChannel, COChannel
from nidaqmx.task.collections import AIChannelCollection, COChannelCollection, DOChannelCollection
from nidaqmx.task.triggering import StartTrigger, Triggers

from instruments.daq import DaqError, DaqOverrunError, DaqTimeoutError, DaqUnavailableError
from instruments.daq.nidaqmx_backend import CONTINUOUS_BUFFER_S, NidaqmxDaq
from instruments.protocols import PressureDaq


def _double(cls, **attributes):
    """An autospec of a real nidaqmx class: a call or attribute the real API lacks fails the test."""
    double = create_autospec(cls, instance=True, spec_set=True)
    for name, value in attributes.items():
        setattr(double, name, value)
    return double


@pytest.fixture
def nidaqmx(mocker):
    """The real ``nidaqmx`` package with its Task, reader and Device replaced by autospecced doubles.

    Properties of ``Task`` are not followed by ``create_autospec``, so each one the driver uses is an
    autospec of the class the real property returns.
    """
    ai_all = _double(AIChannel)
    ai_all.ai_filter_delay = 0.0015
    co_channel = _double(COChannel)
    timing = _double(Timing)
    timing.samp_clk_rate = 25600.0  # what the device coerced the request to
    task = _double(
        nidaqmx_package.Task,
        ai_channels=_double(AIChannelCollection),
        do_channels=_double(DOChannelCollection),
        co_channels=_double(COChannelCollection),
        timing=timing,
        triggers=_double(Triggers, start_trigger=_double(StartTrigger)),
        in_stream=_double(InStream),
    )
    task.ai_channels.all = ai_all
    task.co_channels.add_co_pulse_chan_time.return_value = co_channel
    task.__enter__.return_value = task
    task_class = mocker.patch.object(nidaqmx_package, "Task", autospec=True, return_value=task)
    reader_class = mocker.patch.object(stream_readers, "AnalogMultiChannelReader", autospec=True)
    device_class = mocker.patch.object(nidaqmx_package.system, "Device", autospec=True)
    device_class.return_value.product_type = "NI 9234"
    device_class.return_value.serial_num = 0x1A2B3C4D
    return types.SimpleNamespace(
        Task=task_class,
        task=task,
        reader_class=reader_class,
        reader=reader_class.return_value,
        Device=device_class,
    )


def test_missing_nidaqmx_gives_a_clear_error(mocker):
    mocker.patch.dict(sys.modules, {"nidaqmx": None})
    with pytest.raises(DaqUnavailableError, match=r"pip install 'annular-ctc\[daq\]'"):
        NidaqmxDaq("Dev1")


def test_finite_acquisition_exact_calls(nidaqmx, mocker):
    task = nidaqmx.task
    reader = nidaqmx.reader

    def fill(buffer, number_of_samples_per_channel, timeout):
        buffer[:] = np.arange(buffer.size, dtype=np.float64).reshape(buffer.shape)
        return number_of_samples_per_channel

    reader.read_many_sample.side_effect = fill
    daq = NidaqmxDaq("Dev1")
    assert isinstance(daq, PressureDaq)
    timing = daq.configure(
        ["ai0", "ai1", "ai2", "ai3"], 25000.0, samples_per_channel=5120, start_trigger="/Dev1/PFI0"
    )
    assert task.ai_channels.add_ai_voltage_chan.call_args_list == [
        mocker.call(f"Dev1/ai{i}", min_val=-5.0, max_val=5.0) for i in range(4)
    ]
    task.timing.cfg_samp_clk_timing.assert_called_once_with(
        25000.0, sample_mode=AcquisitionType.FINITE, samps_per_chan=5120
    )
    task.triggers.start_trigger.cfg_dig_edge_start_trig.assert_called_once_with(
        "/Dev1/PFI0", trigger_edge=Edge.RISING
    )
    assert task.ai_channels.all.ai_filter_delay_units == DigitalWidthUnits.SECONDS
    nidaqmx.reader_class.assert_called_once_with(task.in_stream)
    assert timing.sample_rate_hz == 25600.0 and timing.requested_rate_hz == 25000.0
    assert timing.filter_delay_s == 0.0015
    assert timing.filter_delay_samples == pytest.approx(38.4)

    daq.start()
    task.start.assert_called_once_with()
    data = daq.read(100, timeout_s=3.0)
    (buffer,) = reader.read_many_sample.call_args.args
    assert reader.read_many_sample.call_args.kwargs == {"number_of_samples_per_channel": 100, "timeout": 3.0}
    assert buffer.shape == (4, 100) and buffer.dtype == np.float64
    assert data.shape == (4, 100) and data[1, 0] == 100.0
    daq.stop()
    task.stop.assert_called_once_with()
    daq.close()
    task.close.assert_called_once_with()


def test_continuous_acquisition_buffer(nidaqmx):
    task = nidaqmx.task
    timing = NidaqmxDaq("Dev1").configure(["ai0"], 51200.0)
    task.timing.cfg_samp_clk_timing.assert_called_once_with(
        51200.0, sample_mode=AcquisitionType.CONTINUOUS, samps_per_chan=int(51200 * CONTINUOUS_BUFFER_S)
    )
    task.triggers.start_trigger.cfg_dig_edge_start_trig.assert_not_called()
    assert timing.continuous and timing.start_trigger is None


@pytest.mark.parametrize(
    ("code", "error", "match"),
    [
        (-200279, DaqOverrunError, "fell behind"),
        (-200361, DaqOverrunError, "FIFO overflow"),
        (-200284, DaqTimeoutError, "start trigger"),
        (-200088, DaqError, "DAQ error -200088"),
    ],
)
def test_read_errors_become_clear_errors(nidaqmx, code, error, match):
    reader = nidaqmx.reader
    reader.read_many_sample.side_effect = nidaqmx_package.errors.DaqError(
        "Some NI message\nlong details", code
    )
    daq = NidaqmxDaq("Dev1")
    daq.configure(["ai0"], 51200.0, samples_per_channel=1000)
    with pytest.raises(error, match=match) as info:
        daq.read(1000)
    assert info.value.code == code
    assert "Some NI message" in str(info.value)


def test_pulse_and_digital_line(nidaqmx):
    task = nidaqmx.task
    daq = NidaqmxDaq("Dev1")
    daq.pulse("ctr0", high_time_s=0.01, low_time_s=0.002, terminal="/Dev1/PFI1")
    task.co_channels.add_co_pulse_chan_time.assert_called_once_with(
        "Dev1/ctr0", low_time=0.002, high_time=0.01
    )
    assert task.co_channels.add_co_pulse_chan_time.return_value.co_pulse_term == "/Dev1/PFI1"
    task.start.assert_called_once_with()
    task.wait_until_done.assert_called_once()
    line = daq.digital_line("Dev1/port0/line0")
    task.do_channels.add_do_chan.assert_called_once_with("Dev1/port0/line0")
    line.write(True)
    line.write(False)
    assert [c.args for c in task.write.call_args_list] == [(True,), (False,)]
    with pytest.raises(DaqError, match="high_time_s"):
        daq.pulse("ctr0", high_time_s=0.0)


def test_read_before_configure(nidaqmx):
    with pytest.raises(DaqError, match="configure"):
        NidaqmxDaq("Dev1").read(10)


def test_the_doubles_refuse_what_the_real_api_lacks(nidaqmx):
    with pytest.raises(TypeError):
        nidaqmx.task.ai_channels.add_ai_voltage_chan("Dev1/ai0", min_vall=-5.0)
    with pytest.raises(AttributeError):
        nidaqmx.task.timing.sample_clock_rate = 1.0


def test_no_ni_driver_gives_daq_unavailable_with_nis_message():
    """The real nidaqmx package without NI-DAQmx raises DaqNotFoundError (not a DaqError) from Task()."""
    daq = NidaqmxDaq("Dev1")
    with pytest.raises(DaqUnavailableError, match="Could not find an installation of NI-DAQmx"):
        daq.configure(["ai0"], 51200.0, samples_per_channel=100)
    with pytest.raises(DaqUnavailableError, match="DaqNotFoundError"):
        daq.digital_line("Dev1/port0/line0")


def test_any_nidaqmx_error_becomes_daq_unavailable(nidaqmx):
    nidaqmx.Task.side_effect = nidaqmx_package.errors.DaqNotSupportedError("not supported on this OS")
    with pytest.raises(DaqUnavailableError, match="not supported on this OS"):
        NidaqmxDaq("Dev1").configure(["ai0"], 51200.0)


def test_identity_reads_product_and_serial(nidaqmx):
    assert NidaqmxDaq("Dev2").identity() == {
        "device": "Dev2",
        "product_type": "NI 9234",
        "serial_number": "1A2B3C4D",
        "timing": None,
    }
    nidaqmx.Device.assert_called_once_with("Dev2")


def test_solenoid_line_opens_on_the_nidaqmx_backend(nidaqmx):
    from foundation.config import default_sim_rig
    from instruments.digital import open_solenoid_line
    from instruments.protocols import DigitalLine

    rig = default_sim_rig()
    rig.solenoid.backend = "nidaqmx"
    rig.solenoid.line = "Dev1/port1/line3"
    line = open_solenoid_line(rig)
    assert isinstance(line, DigitalLine) and line.name == "Dev1/port1/line3"
    nidaqmx.task.do_channels.add_do_chan.assert_called_once_with("Dev1/port1/line3")
    line.write(True)
    nidaqmx.task.write.assert_called_once_with(True)
    line.close()
    nidaqmx.task.close.assert_called_once_with()
