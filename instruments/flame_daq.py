"""A flame detector (photodiode or UV cell) on an analog input of a DAQ module, read on demand.

Each :meth:`DaqFlameSensor.flame_lit` is one short finite acquisition of ``samples`` samples on the
detector's channel (configure, start, read, stop); the mean voltage against ``threshold_v`` gives the
verdict, with ``polarity`` saying which side is the flame (``high``: a photodiode amplifier whose
output rises with the light; ``low``: a detector that pulls its output down on flame). The module must
not be the pressure DAQ: that one's single input task records the runs, so the flame detector lives on a
second module (rig file ``[flame_monitor]``).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from foundation.config.pressure import SLOWEST_RATE_HZ
from instruments.flame import FlameSensorError
from instruments.protocols import PressureDaq

READ_RATE_HZ = SLOWEST_RATE_HZ
"""The slowest rate of an NI 9234-class module: a poll of 16 samples lasts about 10 ms."""


class DaqFlameSensor:
    """Flame seen when the detector's mean voltage is on the flame side of ``threshold_v``.

    ``igniter`` sparks the igniter where the rig has one under software control (the simulated rig's);
    without it :meth:`ignite` returns ``None`` and the operator lights the flame.
    """

    def __init__(
        self,
        daq: PressureDaq,
        channel: str,
        threshold_v: float,
        polarity: str = "high",
        *,
        samples: int = 16,
        igniter: Callable[[], object] | None = None,
    ) -> None:
        if polarity not in ("high", "low"):
            raise ValueError(f"polarity = {polarity!r}: allowed high, low")
        self.daq = daq
        self.channel = channel
        self.threshold_v = float(threshold_v)
        self.polarity = polarity
        self.samples = int(samples)
        self.igniter = igniter
        self.last_volts: float | None = None
        self._lock = threading.Lock()
        """One acquisition at a time: the interlocks and the ignition both poll the detector."""

    def read_volts(self) -> float:
        """The detector's mean voltage over one short acquisition."""
        with self._lock:
            return self._read_volts()

    def _read_volts(self) -> float:
        try:
            self.daq.configure([self.channel], READ_RATE_HZ, samples_per_channel=self.samples)
            self.daq.start()
            try:
                volts = self.daq.read(self.samples, timeout_s=1.0)
            finally:
                self.daq.stop()
        except Exception as exc:
            raise FlameSensorError(f"flame detector on {self.channel}: {type(exc).__name__}: {exc}") from exc
        self.last_volts = float(volts.mean())
        return self.last_volts

    def flame_lit(self) -> bool | None:
        volts = self.read_volts()
        return volts > self.threshold_v if self.polarity == "high" else volts < self.threshold_v

    def ignite(self) -> bool | None:
        if self.igniter is None:
            return None
        self.igniter()
        return self.flame_lit()

    def close(self) -> None:
        self.daq.close()
