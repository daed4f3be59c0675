"""The forcing interface: what tuning and the sequencer need from a multi-channel signal source.

Any device with these methods fits (the TGA1244 driver, a future other generator). Amplitudes are
always the REAL peak-to-peak voltage at the amplifier input, whatever load setting the device uses.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class Forcing(Protocol):
    """A multi-channel sine source feeding the speaker amplifier."""

    channels: tuple[int, ...]
    """Channel numbers the device offers (1-based)."""

    @property
    def amplitude_limit_vpp(self) -> float:
        """Largest real Vpp this device will accept now (the configured or the unverified ceiling)."""
        ...

    def set_channel(
        self,
        channel: int,
        *,
        freq_hz: float | None = None,
        amplitude_vpp: float | None = None,
        phase_deg: float | None = None,
        output: bool | None = None,
    ) -> None:
        """Change the given settings of one channel (``None`` leaves a setting as it is).

        Limits are checked before anything is sent; a refused or rejected setting raises a
        :class:`foundation.errors.CtcError` subclass.
        """
        ...

    def lock_phases(self) -> None:
        """Lock the channels' phases to one master so that ``phase_deg`` is relative to it."""
        ...

    def outputs_off(self) -> None:
        """Turn every output off (best effort on every channel; raises only after trying all)."""
        ...

    def confirm_outputs_off(self) -> bool:
        """Read every output's state back: True only when the device says all are off."""
        ...
