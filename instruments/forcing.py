"""The forcing interfaces: what tuning and the sequencer need from a multi-channel signal source.

:class:`ForcingOutput` is the capability the tuning and a forcing setting use (set a channel, switch
everything off); :class:`Forcing` is the whole device the sequencer opens (its channels, its amplitude
limit, phase locking). Any device with these methods fits (the TGA1244 driver, the simulator's forcing
adapter, a future other generator). Amplitudes are always the REAL peak-to-peak voltage at the amplifier
input, whatever load setting the device uses.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class ForcingOutput(Protocol):
    """A multi-channel sine source feeding the speaker amplifier."""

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

        ``amplitude_vpp`` is the real Vpp at the amplifier input; ``phase_deg`` is relative to the
        phase-locked master channel (positive advances). Limits are checked before anything is sent; a
        refused or rejected setting raises a :class:`foundation.errors.CtcError` subclass.
        """
        ...

    def outputs_off(self) -> None:
        """Turn every output off (best effort on every channel; raises only after trying all)."""
        ...


@runtime_checkable
class Forcing(ForcingOutput, Protocol):
    """The forcing device as the sequencer opens it."""

    channels: tuple[int, ...]
    """Channel numbers the device offers (1-based)."""

    @property
    def amplitude_limit_vpp(self) -> float:
        """Largest real Vpp this device will accept now (the configured or the unverified ceiling)."""
        ...

    def lock_phases(self) -> None:
        """Lock the channels' phases to one master so that ``phase_deg`` is relative to it."""
        ...

    def confirm_outputs_off(self) -> bool:
        """Read every output's state back: True only when the device says all are off."""
        ...
