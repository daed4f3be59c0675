"""The two capabilities forcing tuning needs, as small Protocols (any device with the methods fits).

The TGA1244 driver implements :class:`ForcingOutput`; the pressure DAQ (through the Kulite chain)
implements :class:`PressureRecorder`. The tuning never knows whether they are real or simulated.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class ForcingOutput(Protocol):
    """A multi-channel sine generator feeding the speaker amplifier."""

    def set_channel(
        self,
        channel: int,
        *,
        freq_hz: float | None = None,
        amplitude_vpp: float | None = None,
        phase_deg: float | None = None,
        output: bool | None = None,
    ) -> None:
        """Change what ``channel`` sends (``None`` leaves a setting unchanged). ``amplitude_vpp`` is the
        real Vpp at the amplifier input; ``phase_deg`` is relative to the phase-locked master channel
        (positive advances); the implementation refuses values outside the rig's limits."""
        ...

    def outputs_off(self) -> None:
        """Switch every output off; must always work."""
        ...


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
