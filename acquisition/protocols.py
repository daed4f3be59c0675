"""The acquisition layer's own Protocols (the devices' are in :mod:`instruments.protocols`).

- :class:`PressureRecorder`: the pressure DAQ through the Kulite chain
  (:class:`acquisition.pressure_recorder.DaqPressureRecorder`, or the simulator's
  :class:`sim.forcing_adapters.SimPressureRecorder`); the forcing it tunes is
  :class:`instruments.protocols.ForcingOutput`. The tuning never knows whether they are real or simulated.
- :class:`Prompter`: the operator's answers (:mod:`acquisition.prompts`, or the simulated operator).

The hot tuning's callable type, ``acquisition.hot_tuning.Tuner``, stays beside its implementation.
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


class Prompter(Protocol):
    """Ask the operator; returns True for yes/done, False for no."""

    def ask(self, message: str, *, default: bool = True) -> bool: ...
