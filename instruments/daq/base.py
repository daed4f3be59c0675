"""The pressure DAQ interface (a Protocol), its timing record and its typed errors.

Every backend (NI-DAQmx, the simulator link) gives the same things: analog input channels at a rate
the device coerces (read it back from :class:`DaqTiming`, never assume the request), finite or
continuous acquisition, an optional digital start trigger, reads as float64 volts shaped
``(channels, samples)``, a TTL pulse from a counter, and digital output lines.

A delta-sigma DAQ delays its data by a fixed filter delay: sample ``k`` after the trigger is the input
at ``t_trigger + k / rate - filter_delay_s``. The delay is read back where the device reports it and is
recorded in :class:`DaqTiming`; correct timestamps with :meth:`DaqTiming.sample_times_s`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from foundation.errors import CtcError

ERR_FELL_BEHIND = -200279
"""The application fell behind: samples were overwritten before they were read."""
ERR_FIFO_OVERFLOW = -200361
"""The device's onboard FIFO overflowed (bus too slow for the rate)."""
ERR_READ_TIMEOUT = -200284
"""The requested samples did not arrive within the timeout (often: no start trigger)."""


class DaqError(CtcError):
    """A DAQ operation failed; ``code`` is the NI-DAQmx error code when there is one."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


class DaqOverrunError(DaqError):
    """Samples were lost (-200279 fell behind, -200361 FIFO overflow): the record has a gap."""


class DaqTimeoutError(DaqError):
    """A read timed out (-200284)."""


class DaqUnavailableError(DaqError):
    """The backend cannot run here (e.g. nidaqmx or NI's driver is not installed)."""


def error_for_code(code: int, detail: str) -> DaqError:
    """The typed error for an NI-DAQmx error ``code``, with a message that says what to do."""
    if code == ERR_FELL_BEHIND:
        return DaqOverrunError(
            f"DAQ overrun ({code}): the program fell behind and samples were overwritten; read more often "
            f"or in larger blocks, or lower daq.sample_rate_hz. {detail}",
            code,
        )
    if code == ERR_FIFO_OVERFLOW:
        return DaqOverrunError(
            f"DAQ onboard FIFO overflow ({code}): the bus cannot keep up; lower daq.sample_rate_hz or the "
            f"number of channels. {detail}",
            code,
        )
    if code == ERR_READ_TIMEOUT:
        return DaqTimeoutError(
            f"DAQ read timed out ({code}): the samples did not arrive; check that the start trigger "
            f"fires and that the timeout covers the record. {detail}",
            code,
        )
    return DaqError(f"DAQ error {code}: {detail}", code)


@dataclass(frozen=True)
class DaqTiming:
    """How an acquisition was actually configured (what the device accepted)."""

    channels: tuple[str, ...]
    requested_rate_hz: float
    sample_rate_hz: float
    """The rate the device coerced the request to."""
    samples_per_channel: int | None
    """Finite record length; ``None`` for continuous acquisition."""
    start_trigger: str | None
    filter_delay_s: float

    @property
    def continuous(self) -> bool:
        return self.samples_per_channel is None

    @property
    def filter_delay_samples(self) -> float:
        return self.filter_delay_s * self.sample_rate_hz

    def sample_times_s(self, first_sample: int, count: int, trigger_time_s: float = 0.0) -> np.ndarray:
        """Input times of samples ``first_sample .. first_sample + count - 1`` (filter delay removed)."""
        index = first_sample + np.arange(count, dtype=np.float64)
        return trigger_time_s + index / self.sample_rate_hz - self.filter_delay_s

    def as_attrs(self) -> dict[str, object]:
        """HDF5-friendly attributes (units in the names)."""
        return {
            "channels": list(self.channels),
            "requested_rate_hz": self.requested_rate_hz,
            "sample_rate_hz": self.sample_rate_hz,
            "samples_per_channel": -1 if self.samples_per_channel is None else self.samples_per_channel,
            "start_trigger": self.start_trigger or "",
            "filter_delay_s": self.filter_delay_s,
            "filter_delay_samples": self.filter_delay_samples,
        }


@runtime_checkable
class DigitalOutput(Protocol):
    """One digital output line (what the fuel solenoid's heartbeat writes)."""

    name: str
    """Full physical name of the line (also makes it an :class:`instruments.digital.DigitalLine`)."""

    def write(self, value: bool) -> None: ...

    def close(self) -> None: ...


@runtime_checkable
class PressureDaq(Protocol):
    """A dynamic-signal DAQ recording the Kulite pressures and the camera's exposure pulses."""

    timing: DaqTiming | None
    """The last accepted configuration (``None`` before :meth:`configure`)."""

    simulated_trigger_time_s: float | None
    """A simulated DAQ: its last start trigger on the simulator's clock (from the first read after it),
    which ties the record to the simulator's own time (``ctc sim truth-q``); ``None`` on hardware."""

    def configure(
        self,
        channels: Sequence[str],
        sample_rate_hz: float,
        *,
        samples_per_channel: int | None = None,
        start_trigger: str | None = None,
        range_v: float = 5.0,
    ) -> DaqTiming:
        """Set up analog input on ``channels`` (e.g. ``"ai0"``); ``samples_per_channel=None``: continuous."""
        ...

    def start(self) -> None:
        """Arm the acquisition (it starts now, or at the start trigger's rising edge)."""
        ...

    def read(self, samples_per_channel: int, timeout_s: float = 10.0) -> np.ndarray:
        """The next samples as float64 volts shaped ``(channels, samples_per_channel)``."""
        ...

    def stop(self) -> None:
        """Stop the acquisition (the configuration stays)."""
        ...

    def pulse(
        self, counter: str, *, high_time_s: float, low_time_s: float = 1e-3, terminal: str | None = None
    ) -> None:
        """Emit one TTL pulse of ``high_time_s`` from ``counter`` (e.g. ``"ctr0"``), on ``terminal``."""
        ...

    def digital_line(self, line: str) -> DigitalOutput:
        """A digital output line (full physical name, e.g. ``"Dev1/port0/line0"``)."""
        ...

    def close(self) -> None:
        """Release the device."""
        ...


def check_request(channels: Sequence[str], sample_rate_hz: float, samples_per_channel: int | None) -> None:
    """Refuse an empty channel list, a non-positive rate or record length before touching the device."""
    if not channels:
        raise DaqError("channels: at least one analog input channel is needed")
    if len(set(channels)) != len(channels):
        raise DaqError(f"channels = {list(channels)}: a channel is listed twice")
    if not sample_rate_hz > 0:
        raise DaqError(f"sample_rate_hz = {sample_rate_hz!r}: must be > 0")
    if samples_per_channel is not None and samples_per_channel < 2:
        raise DaqError(f"samples_per_channel = {samples_per_channel!r}: must be >= 2 (None for continuous)")


def check_pulse(high_time_s: float, low_time_s: float) -> None:
    """A counter pulse needs positive high and low times."""
    if not (high_time_s > 0 and low_time_s > 0):
        raise DaqError(f"pulse: high_time_s = {high_time_s!r} and low_time_s = {low_time_s!r} must be > 0")
