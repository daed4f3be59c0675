"""The NI-DAQmx backend (NI 9234-class dynamic signal acquisition) through the ``nidaqmx`` package.

``nidaqmx`` needs NI's driver, which this package cannot ship: it is imported when a
:class:`NidaqmxDaq` is created, and a missing package or driver gives a :class:`DaqUnavailableError`
saying how to install it (``pip install 'annular-ctc[daq]'`` plus NI-DAQmx from ni.com).

The NI 9234 runs at 51.2 kS/s divided by 1..31; DAQmx coerces any requested rate, so the actual rate
is read back from ``task.timing.samp_clk_rate`` and the filter delay from the channels'
``ai_filter_delay`` (in seconds), and both go into :class:`DaqTiming`.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from instruments.daq.base import (
    DaqError,
    DaqTiming,
    DaqUnavailableError,
    check_pulse,
    check_request,
    error_for_code,
)

log = logging.getLogger(__name__)

CONTINUOUS_BUFFER_S = 10.0
"""Host buffer of a continuous acquisition, seconds of samples."""


def _import_nidaqmx() -> Any:
    try:
        import nidaqmx
        import nidaqmx.constants
        import nidaqmx.errors
        import nidaqmx.stream_readers
        import nidaqmx.system
    except ImportError as exc:
        raise DaqUnavailableError(
            "daq.backend = 'nidaqmx' needs the nidaqmx package and NI-DAQmx: pip install 'annular-ctc[daq]' "
            f"and install NI-DAQmx from ni.com ({exc})"
        ) from exc
    return nidaqmx


def open_digital_line(line: str) -> NidaqmxDigitalLine:
    """A digital output line (``"Dev1/port0/line0"``) in its own DAQmx task, without a pressure DAQ."""
    return NidaqmxDigitalLine(_import_nidaqmx(), line)


class NidaqmxDigitalLine:
    """One digital output line in its own DAQmx task."""

    def __init__(self, nidaqmx: Any, line: str) -> None:
        self._nidaqmx = nidaqmx
        self.line = line
        self.name = line  # instruments.protocols.DigitalLine (the solenoid's heartbeat can use it)
        with _translated(nidaqmx):
            self._task = nidaqmx.Task()
            self._task.do_channels.add_do_chan(line)

    def write(self, level: bool) -> None:
        with _translated(self._nidaqmx):
            self._task.write(bool(level))

    def close(self) -> None:
        with _translated(self._nidaqmx):
            self._task.close()


@contextlib.contextmanager
def _translated(nidaqmx: Any) -> Iterator[None]:
    """Turn ``nidaqmx.errors.DaqError`` into our typed errors, and any other ``nidaqmx.errors.Error``
    (``DaqNotFoundError``: NI-DAQmx is not installed; ``DaqNotSupportedError``; ``RpcError``) into a
    :class:`DaqUnavailableError` carrying NI's message."""
    try:
        yield
    except nidaqmx.errors.DaqError as exc:
        raise error_for_code(int(exc.error_code), _first_line(exc)) from exc
    except nidaqmx.errors.Error as exc:
        raise DaqUnavailableError(
            f"daq.backend = 'nidaqmx': NI-DAQmx cannot run here ({type(exc).__name__}: {_first_line(exc)}); "
            "install NI-DAQmx from ni.com"
        ) from exc


def _first_line(exc: BaseException) -> str:
    text = str(exc)
    return text.splitlines()[0] if text else ""


class NidaqmxDaq:
    """A :class:`~instruments.protocols.PressureDaq` on an NI device (``device``: e.g. ``"Dev1"``)."""

    def __init__(self, device: str = "Dev1") -> None:
        self._nidaqmx = _import_nidaqmx()
        self.device = device
        self.timing: DaqTiming | None = None
        self.simulated_trigger_time_s: float | None = None  # hardware: no simulator clock
        self._task: Any = None
        self._reader: Any = None

    def configure(
        self,
        channels: Sequence[str],
        sample_rate_hz: float,
        *,
        samples_per_channel: int | None = None,
        start_trigger: str | None = None,
        range_v: float = 5.0,
    ) -> DaqTiming:
        check_request(channels, sample_rate_hz, samples_per_channel)
        nidaqmx = self._nidaqmx
        constants = nidaqmx.constants
        self._close_task()
        with _translated(nidaqmx):
            task = nidaqmx.Task()
            self._task = task
            for channel in channels:
                task.ai_channels.add_ai_voltage_chan(
                    f"{self.device}/{channel}", min_val=-range_v, max_val=range_v
                )
            if samples_per_channel is None:
                mode = constants.AcquisitionType.CONTINUOUS
                buffer = int(round(sample_rate_hz * CONTINUOUS_BUFFER_S))
            else:
                mode = constants.AcquisitionType.FINITE
                buffer = int(samples_per_channel)
            task.timing.cfg_samp_clk_timing(sample_rate_hz, sample_mode=mode, samps_per_chan=buffer)
            if start_trigger:
                task.triggers.start_trigger.cfg_dig_edge_start_trig(
                    start_trigger, trigger_edge=constants.Edge.RISING
                )
            actual_hz = float(task.timing.samp_clk_rate)
            task.ai_channels.all.ai_filter_delay_units = constants.DigitalWidthUnits.SECONDS
            delay_s = float(task.ai_channels.all.ai_filter_delay)
            self._reader = nidaqmx.stream_readers.AnalogMultiChannelReader(task.in_stream)
        if actual_hz != sample_rate_hz:
            log.info("DAQ coerced %.6g Hz to %.6g Hz", sample_rate_hz, actual_hz)
        self.timing = DaqTiming(
            channels=tuple(channels),
            requested_rate_hz=float(sample_rate_hz),
            sample_rate_hz=actual_hz,
            samples_per_channel=samples_per_channel,
            start_trigger=start_trigger,
            filter_delay_s=delay_s,
        )
        return self.timing

    def _configured_task(self) -> Any:
        if self._task is None or self.timing is None:
            raise DaqError("the DAQ is not configured: call configure() first")
        return self._task

    def start(self) -> None:
        task = self._configured_task()
        with _translated(self._nidaqmx):
            task.start()

    def read(self, samples_per_channel: int, timeout_s: float = 10.0) -> np.ndarray:
        self._configured_task()
        assert self.timing is not None
        buffer = np.zeros((len(self.timing.channels), int(samples_per_channel)), dtype=np.float64)
        with _translated(self._nidaqmx):
            self._reader.read_many_sample(
                buffer, number_of_samples_per_channel=int(samples_per_channel), timeout=timeout_s
            )
        return buffer

    def stop(self) -> None:
        if self._task is not None:
            with _translated(self._nidaqmx):
                self._task.stop()

    def pulse(
        self, counter: str, *, high_time_s: float, low_time_s: float = 1e-3, terminal: str | None = None
    ) -> None:
        check_pulse(high_time_s, low_time_s)
        nidaqmx = self._nidaqmx
        with _translated(nidaqmx), nidaqmx.Task() as task:
            channel = task.co_channels.add_co_pulse_chan_time(
                f"{self.device}/{counter}", low_time=low_time_s, high_time=high_time_s
            )
            if terminal:
                channel.co_pulse_term = terminal
            task.start()
            task.wait_until_done(timeout=10.0 + high_time_s + low_time_s)

    def identity(self) -> dict[str, object]:
        """The device as NI-DAQmx reports it (product type, serial number; read-only) and its timing."""
        with _translated(self._nidaqmx):
            device = self._nidaqmx.system.Device(self.device)
            return {
                "device": self.device,
                "product_type": str(device.product_type),
                "serial_number": f"{int(device.serial_num):X}",
                "timing": None if self.timing is None else self.timing.as_attrs(),
            }

    def digital_line(self, line: str) -> NidaqmxDigitalLine:
        return NidaqmxDigitalLine(self._nidaqmx, line)

    def _close_task(self) -> None:
        if self._task is not None:
            task, self._task, self._reader = self._task, None, None
            with _translated(self._nidaqmx):
                task.close()

    def close(self) -> None:
        self._close_task()
