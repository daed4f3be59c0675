"""The NI-DAQmx backend: the exact nidaqmx calls, checked with pytest-mock (NI's driver cannot run here)."""

from __future__ import annotations

import enum
import sys
import types

import numpy as np
import pytest

from instruments.daq import DaqError, DaqOverrunError, DaqTimeoutError, DaqUnavailableError, PressureDaq
from instruments.daq.nidaqmx_backend import CONTINUOUS_BUFFER_S, NidaqmxDaq


class AcquisitionType(enum.Enum):
    FINITE = 10178
    CONTINUOUS = 10123


class Edge(enum.Enum):
    RISING = 10280
    FALLING = 10171


class DigitalWidthUnits(enum.Enum):
    SAMPLE_CLOCK_PERIODS = 10286
    SECONDS = 10364


class FakeDaqError(Exception):
    """Stands in for ``nidaqmx.errors.DaqError`` (message, error_code)."""

    def __init__(self, message: str, error_code: int) -> None:
        super().__init__(message)
        self.error_code = error_code


@pytest.fixture
def nidaqmx(mocker):
    """A stand-in ``nidaqmx`` package whose Task and reader are mocks we can inspect."""
    package = types.ModuleType("nidaqmx")
    constants = types.ModuleType("nidaqmx.constants")
    constants.AcquisitionType, constants.Edge, constants.DigitalWidthUnits = (
        AcquisitionType,
        Edge,
        DigitalWidthUnits,
    )
    errors = types.ModuleType("nidaqmx.errors")
    errors.DaqError = FakeDaqError
    readers = types.ModuleType("nidaqmx.stream_readers")
    readers.AnalogMultiChannelReader = mocker.MagicMock(name="AnalogMultiChannelReader")
    package.constants, package.errors, package.stream_readers = constants, errors, readers
    package.Task = mocker.MagicMock(name="Task")
    task = package.Task.return_value
    task.__enter__.return_value = task
    task.timing.samp_clk_rate = 25600.0  # what the device coerced the request to
    task.ai_channels.all.ai_filter_delay = 0.0015
    mocker.patch.dict(
        sys.modules,
        {
            "nidaqmx": package,
            "nidaqmx.constants": constants,
            "nidaqmx.errors": errors,
            "nidaqmx.stream_readers": readers,
        },
    )
    return package


def test_missing_nidaqmx_gives_a_clear_error(mocker):
    mocker.patch.dict(sys.modules, {"nidaqmx": None})
    with pytest.raises(DaqUnavailableError, match=r"pip install 'annular-ctc\[daq\]'"):
        NidaqmxDaq("Dev1")


def test_finite_acquisition_exact_calls(nidaqmx, mocker):
    task = nidaqmx.Task.return_value
    reader = nidaqmx.stream_readers.AnalogMultiChannelReader.return_value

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
    nidaqmx.stream_readers.AnalogMultiChannelReader.assert_called_once_with(task.in_stream)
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
    task = nidaqmx.Task.return_value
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
    reader = nidaqmx.stream_readers.AnalogMultiChannelReader.return_value
    reader.read_many_sample.side_effect = FakeDaqError("Some NI message\nlong details", code)
    daq = NidaqmxDaq("Dev1")
    daq.configure(["ai0"], 51200.0, samples_per_channel=1000)
    with pytest.raises(error, match=match) as info:
        daq.read(1000)
    assert info.value.code == code
    assert "Some NI message" in str(info.value)


def test_pulse_and_digital_line(nidaqmx):
    task = nidaqmx.Task.return_value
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
