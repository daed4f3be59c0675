"""The DAQ backend for the simulated rig: the same interface, over ``foundation/simlink.py``.

The simulated device runs in the simulator process (``ctc sim serve``) or in-process; this backend
only speaks the link (methods ``daq.configure``, ``daq.start``, ``daq.read``, ``daq.stop``,
``daq.pulse``, ``daq.line_write``) and turns the device's error codes into the same typed errors as
the NI backend.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from foundation.simlink import SimLinkClient, SimLinkError
from instruments.daq.base import DaqError, DaqTiming, check_pulse, check_request, error_for_code

_CODE = re.compile(r"DAQmx error (-\d+): (.*)")
_LINK_MARGIN_S = 5.0
"""Extra real seconds the link waits beyond a read's own timeout."""


def _call(client: SimLinkClient, method: str, params: dict[str, Any] | None = None) -> tuple[Any, bytes]:
    try:
        return client.call(method, params)
    except SimLinkError as exc:
        match = _CODE.search(str(exc))
        if match:
            raise error_for_code(int(match.group(1)), match.group(2)) from exc
        raise DaqError(f"simulated DAQ ({method}): {exc}") from exc


class SimLinkDigitalLine:
    """A digital output line of the simulated DAQ."""

    def __init__(self, client: SimLinkClient, line: str, prefix: str = "daq") -> None:
        self._client = client
        self._method = f"{prefix}.line_write"
        self.line = line
        self.name = line  # instruments.protocols.DigitalLine (the solenoid's heartbeat can use it)

    def write(self, level: bool) -> None:
        _call(self._client, self._method, {"line": self.line, "value": bool(level)})

    def close(self) -> None:
        """Nothing to release (the link belongs to the DAQ)."""


class SimLinkDaq:
    """A :class:`~instruments.protocols.PressureDaq` reached over a :class:`SimLinkClient`."""

    def __init__(self, client: SimLinkClient, *, prefix: str = "daq", owns_client: bool = False) -> None:
        self._client = client
        self._prefix = prefix
        self._owns_client = owns_client
        self.timing: DaqTiming | None = None
        self.simulated_trigger_time_s: float | None = None

    @classmethod
    def connect(cls, host: str, port: int, *, prefix: str = "daq", timeout_s: float = 30.0) -> SimLinkDaq:
        """Open a link to the simulator at ``host:port`` (loopback)."""
        try:
            client = SimLinkClient(host, port, timeout_s=timeout_s)
        except OSError as exc:
            raise DaqError(f"simulated DAQ at {host}:{port}: cannot connect: {exc}") from exc
        return cls(client, prefix=prefix, owns_client=True)

    def identity(self) -> dict[str, object]:
        """The simulated DAQ has no product or serial number: it says what it is and its timing."""
        return {"simulated": True, "timing": None if self.timing is None else self.timing.as_attrs()}

    def _method(self, action: str) -> str:
        return f"{self._prefix}.{action}"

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
        result, _ = _call(
            self._client,
            self._method("configure"),
            {
                "channels": list(channels),
                "sample_rate_hz": float(sample_rate_hz),
                "samples_per_channel": samples_per_channel,
                "start_trigger": start_trigger,
                "range_v": float(range_v),
            },
        )
        self.timing = DaqTiming(
            channels=tuple(channels),
            requested_rate_hz=float(sample_rate_hz),
            sample_rate_hz=float(result["sample_rate_hz"]),
            samples_per_channel=samples_per_channel,
            start_trigger=start_trigger,
            filter_delay_s=float(result["filter_delay_s"]),
        )
        return self.timing

    def start(self) -> None:
        _call(self._client, self._method("start"))

    def read(self, samples_per_channel: int, timeout_s: float = 10.0) -> np.ndarray:
        if self.timing is None:
            raise DaqError("the DAQ is not configured: call configure() first")
        result, payload = _call(
            self._client,
            self._method("read"),
            {"samples_per_channel": int(samples_per_channel), "timeout_s": timeout_s},
        )
        if result.get("trigger_time_s") is not None:
            self.simulated_trigger_time_s = float(result["trigger_time_s"])
        shape = tuple(result["shape"])
        expected = (len(self.timing.channels), int(samples_per_channel))
        if shape != expected or len(payload) != 8 * expected[0] * expected[1]:
            raise DaqError(
                f"simulated DAQ returned shape {shape} ({len(payload)} bytes), expected {expected}"
            )
        return np.frombuffer(payload, dtype="<f8").reshape(shape).astype(np.float64)

    def stop(self) -> None:
        _call(self._client, self._method("stop"))

    def pulse(
        self, counter: str, *, high_time_s: float, low_time_s: float = 1e-3, terminal: str | None = None
    ) -> None:
        check_pulse(high_time_s, low_time_s)
        _call(
            self._client,
            self._method("pulse"),
            {"counter": counter, "high_time_s": high_time_s, "low_time_s": low_time_s, "terminal": terminal},
        )

    def digital_line(self, line: str) -> SimLinkDigitalLine:
        return SimLinkDigitalLine(self._client, line, self._prefix)

    def close(self) -> None:
        if self._owns_client:
            self._client.close()
