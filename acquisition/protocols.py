"""The acquisition layer's own capability: a pressure recorder (any object with the methods fits).

The pressure DAQ through the Kulite chain (:class:`acquisition.pressure_recorder.DaqPressureRecorder`)
implements :class:`PressureRecorder`; the forcing it tunes is :class:`instruments.forcing.ForcingOutput`.
The tuning never knows whether they are real or simulated.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class PressureRecorder(Protocol):
    """Records the dynamic pressures of the annulus sensors, in pascals."""

    @property
    def sensor_angles_deg(self) -> Sequence[float]:
        """Azimuth of each recorded sensor (column order), deg ACW from above."""
        ...

    def record(self, duration_s: float) -> tuple[np.ndarray, float]:
        """Record ``duration_s`` seconds now: ``(pressure_pa (samples, sensors), sample_rate_hz)``,
        with the actual (coerced) sample rate."""
        ...
