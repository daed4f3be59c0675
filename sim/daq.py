"""The simulated dynamic-signal DAQ, served over ``foundation/simlink.py``.

It samples a signal source in simulated time, as an NI 9234-class device would:

- rates are 51.2 kS/s divided by 1..31; a request is coerced to the nearest allowed rate at or above
  it (capped at 51.2 kS/s) and the actual rate is reported back;
- a fixed delta-sigma filter delay: data sample ``k`` after the trigger is the input at
  ``t_trigger + k / rate - filter_delay_s``;
- samples become available as simulated time passes (reads wait on the injected clock);
- a continuous acquisition read too late (more than ``buffer_s`` behind) fails with -200279, and an
  injected FIFO fault fails with -200361; a read that does not complete in time fails with -200284;
- inputs beyond the range clip, as the ADC does.

The source is a callable ``source(t_s) -> {channel: volts}`` that the rig model supplies (pressures
through the Kulite chain and the camera's exposure pulse); channels it does not name read 0 V.
Digital line writes and counter pulses are passed to callbacks so the rig model can react (the fuel
solenoid's heartbeat); a pulse on the start-trigger terminal fires the start trigger.

Link methods (``"daq.<action>"``): configure, start, read, stop, pulse, line_write, fire_trigger, status.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from foundation.clock import Clock
from foundation.config.pressure import BASE_RATE_HZ, Daq
from foundation.simlink import SimLinkServer

log = logging.getLogger(__name__)

Source = Callable[[np.ndarray], dict[str, np.ndarray]]
"""``source(t_s)`` -> volts per channel name (arrays shaped like ``t_s``)."""

FELL_BEHIND = -200279
FIFO_OVERFLOW = -200361
READ_TIMEOUT = -200284
_WAIT_STEP_S = 0.01


class SimDaqError(RuntimeError):
    """A simulated device error; the message carries the NI-DAQmx code as ``DAQmx error <code>``."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(f"DAQmx error {code}: {message}")
        self.code = code


def coerce_rate_hz(requested_hz: float) -> float:
    """The NI 9234 rate used for a request: 51.2 kHz / n, the smallest n giving at least the request."""
    divisor = max(1, min(31, math.floor(BASE_RATE_HZ / requested_hz + 1e-9)))
    return BASE_RATE_HZ / divisor


class SimDaq:
    """The device state and its sampling; :meth:`register` serves it on a :class:`SimLinkServer`."""

    def __init__(
        self,
        clock: Clock,
        source: Source | None = None,
        *,
        filter_delay_samples: float = 38.4,
        buffer_s: float = 10.0,
        noise_v: float = 0.0,
        seed: int = 0,
        on_line: Callable[[str, bool, float], None] | None = None,
        on_pulse: Callable[[str, str | None, float, float], None] | None = None,
    ) -> None:
        self.clock = clock
        self.source = source
        self.filter_delay_samples = filter_delay_samples
        self.buffer_s = buffer_s
        self.noise_v = noise_v
        self.on_line = on_line
        self.on_pulse = on_pulse
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._config: dict[str, Any] | None = None
        self._armed = False
        self._trigger_time_s: float | None = None
        self._cursor = 0
        self._fifo_fault = False
        self.lines: dict[str, bool] = {}
        """Last value written to each digital line."""

    @classmethod
    def from_config(cls, daq: Daq, clock: Clock, source: Source | None = None, **kwargs: Any) -> SimDaq:
        """A simulated device with the rig's ``daq.filter_delay_samples``."""
        return cls(clock, source, filter_delay_samples=daq.filter_delay_samples, **kwargs)

    # --- device actions ------------------------------------------------------------------------
    def configure(
        self,
        channels: Sequence[str],
        sample_rate_hz: float,
        samples_per_channel: int | None = None,
        start_trigger: str | None = None,
        range_v: float = 5.0,
    ) -> dict[str, Any]:
        if not channels or not sample_rate_hz > 0:
            raise SimDaqError(-200077, f"invalid channels {list(channels)} or rate {sample_rate_hz!r}")
        rate = coerce_rate_hz(float(sample_rate_hz))
        with self._lock:
            self._config = {
                "channels": list(channels),
                "sample_rate_hz": rate,
                "samples_per_channel": samples_per_channel,
                "start_trigger": start_trigger or None,
                "range_v": float(range_v),
            }
            self._armed = False
            self._trigger_time_s = None
            self._cursor = 0
        return {"sample_rate_hz": rate, "filter_delay_s": self.filter_delay_samples / rate}

    def start(self) -> dict[str, Any]:
        with self._lock:
            config = self._require_config()
            self._armed = True
            self._cursor = 0
            self._trigger_time_s = None if config["start_trigger"] else self.clock.now()
            return {"trigger_time_s": self._trigger_time_s}

    def fire_trigger(self, time_s: float | None = None) -> dict[str, Any]:
        """The start trigger's rising edge (from a counter pulse or from the rig model)."""
        with self._lock:
            if self._armed and self._trigger_time_s is None:
                self._trigger_time_s = self.clock.now() if time_s is None else float(time_s)
            return {"trigger_time_s": self._trigger_time_s}

    def inject_fifo_overflow(self) -> None:
        """Fault: the next read fails as an onboard FIFO overflow (-200361)."""
        self._fifo_fault = True

    def read(self, samples_per_channel: int, timeout_s: float = 10.0) -> tuple[dict[str, Any], np.ndarray]:
        """Wait (simulated time) for the next samples; returns ({t0_s, first_sample}, volts (channels, n))."""
        n = int(samples_per_channel)
        deadline = time.monotonic() + timeout_s
        with self._lock:
            config = self._require_config()
            if not self._armed:
                raise SimDaqError(-200473, "read before start")
            if self._fifo_fault:
                self._fifo_fault = False
                raise SimDaqError(FIFO_OVERFLOW, "onboard device memory overflow (injected fault)")
            total = config["samples_per_channel"]
            if total is not None and self._cursor + n > total:
                raise SimDaqError(-200278, f"samples {self._cursor}..{self._cursor + n} are beyond {total}")
        rate = config["sample_rate_hz"]
        while True:
            with self._lock:
                trigger = self._trigger_time_s
            now = self.clock.now()
            if trigger is not None and now >= trigger + (self._cursor + n) / rate:
                break
            if time.monotonic() >= deadline:
                raise SimDaqError(READ_TIMEOUT, "the requested samples did not arrive within the timeout")
            wait = _WAIT_STEP_S if trigger is None else trigger + (self._cursor + n) / rate - now
            self.clock.sleep(min(max(wait, 0.0), 0.25) or _WAIT_STEP_S)
        with self._lock:
            if total is None and now - (trigger + self._cursor / rate) > self.buffer_s:
                raise SimDaqError(FELL_BEHIND, "samples were overwritten before they were read")
            first = self._cursor
            self._cursor += n
        delay_s = self.filter_delay_samples / rate
        t_s = trigger + (first + np.arange(n, dtype=np.float64)) / rate - delay_s
        volts = self._sample(config, t_s)
        return {"trigger_time_s": trigger, "first_sample": first}, volts

    def _sample(self, config: dict[str, Any], t_s: np.ndarray) -> np.ndarray:
        values = self.source(t_s) if self.source is not None else {}
        out = np.zeros((len(config["channels"]), t_s.size), dtype=np.float64)
        for row, channel in enumerate(config["channels"]):
            if channel in values:
                out[row] = np.broadcast_to(np.asarray(values[channel], dtype=np.float64), t_s.shape)
        if self.noise_v:
            out += self._rng.normal(0.0, self.noise_v, out.shape)
        limit = config["range_v"]
        return np.clip(out, -limit, limit)

    def stop(self) -> None:
        with self._lock:
            self._armed = False

    def pulse(
        self, counter: str, high_time_s: float, low_time_s: float, terminal: str | None
    ) -> dict[str, Any]:
        time_s = self.clock.now()
        if self.on_pulse is not None:
            self.on_pulse(counter, terminal, high_time_s, time_s)
        with self._lock:
            trigger_line = self._config["start_trigger"] if self._config else None
        if terminal and trigger_line and terminal == trigger_line:
            self.fire_trigger(time_s)
        self.clock.sleep(high_time_s + low_time_s)
        return {"time_s": time_s}

    def line_write(self, line: str, value: bool) -> None:
        self.lines[line] = bool(value)
        if self.on_line is not None:
            self.on_line(line, bool(value), self.clock.now())

    def status(self) -> dict[str, Any]:
        with self._lock:
            return {
                "configured": self._config,
                "armed": self._armed,
                "trigger_time_s": self._trigger_time_s,
                "samples_read": self._cursor,
            }

    def _require_config(self) -> dict[str, Any]:
        if self._config is None:
            raise SimDaqError(-200478, "the task is not configured")
        return self._config

    # --- link ----------------------------------------------------------------------------------
    def register(self, server: SimLinkServer, prefix: str = "daq") -> None:
        """Serve this device's methods as ``"<prefix>.<action>"``."""

        def configure(params: dict[str, Any], _: bytes) -> tuple[Any, bytes]:
            return self.configure(
                params["channels"],
                params["sample_rate_hz"],
                params.get("samples_per_channel"),
                params.get("start_trigger"),
                params.get("range_v", 5.0),
            ), b""

        def read(params: dict[str, Any], _: bytes) -> tuple[Any, bytes]:
            info, volts = self.read(params["samples_per_channel"], params.get("timeout_s", 10.0))
            info["shape"] = list(volts.shape)
            return info, volts.astype("<f8").tobytes(order="C")

        def pulse(params: dict[str, Any], _: bytes) -> tuple[Any, bytes]:
            return self.pulse(
                params["counter"], params["high_time_s"], params["low_time_s"], params.get("terminal")
            ), b""

        def line_write(params: dict[str, Any], _: bytes) -> tuple[Any, bytes]:
            self.line_write(params["line"], params["value"])
            return None, b""

        handlers = {
            "configure": configure,
            "start": lambda params, _: (self.start(), b""),
            "read": read,
            "stop": lambda params, _: (self.stop(), b""),
            "pulse": pulse,
            "line_write": line_write,
            "fire_trigger": lambda params, _: (self.fire_trigger(params.get("time_s")), b""),
            "status": lambda params, _: (self.status(), b""),
        }
        for action, handler in handlers.items():
            server.register(f"{prefix}.{action}", handler)
