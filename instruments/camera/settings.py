"""Recording settings and their checks: against the rig config before connecting, the device after.

A plan that the camera cannot record must fail before anything is touched, with a message that names
the field, the value and what is allowed (``check_capabilities``). Once connected, the camera's own
lists are the final word (``check_device_lists``): the capability table in the rig config is what we
*believe* the camera offers, the device lists are what it does offer.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

from foundation.config.camera import Capabilities
from instruments.camera.errors import CameraSettingsError

TriggerMode = Literal["start", "center", "end", "manual"]
TriggerSource = Literal["external", "software"]


@dataclass(frozen=True)
class CameraSettings:
    """What to record. Resolution is ``(cols, rows)`` as the camera lists it; images are (rows, cols)."""

    frame_rate_hz: float
    """Record rate, frames per second."""
    shutter_s: float
    """Exposure time per frame, s (at most one frame period)."""
    cols: int
    rows: int
    bit_depth: int
    """Bits per pixel of the stored frames: 8, 12 or 16 (12-bit data is transferred as 16-bit)."""
    frame_count: int
    trigger_mode: TriggerMode = "start"
    trigger_source: TriggerSource = "external"
    """``external``: the TTL at the trigger input; ``software``: :meth:`Camera.trigger` sends it."""

    @property
    def image_shape(self) -> tuple[int, int]:
        """(rows, cols) of each frame."""
        return (self.rows, self.cols)

    @property
    def duration_s(self) -> float:
        """Recording length after the trigger, s."""
        return self.frame_count / self.frame_rate_hz

    def as_attrs(self) -> dict[str, float | int | str]:
        """Plain values for HDF5 attributes of ``/camera``."""
        return {k: v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class DeviceLists:
    """What the connected camera says it offers (from ``PDC_Get...List`` or the simulator)."""

    frame_rates_hz: tuple[float, ...]
    resolutions: tuple[tuple[int, int], ...]
    """(cols, rows)."""
    shutter_fps: tuple[float, ...]
    """Shutter speeds as 1/exposure (the PDC SDK lists shutters this way)."""
    trigger_modes: tuple[str, ...]
    max_bit_depth: int = 12
    external_out_modes: dict[int, tuple[int, ...]] = field(default_factory=dict)
    """Output port -> PDC mode codes it offers."""


def _refuse(name: str, value: object, allowed: str) -> CameraSettingsError:
    return CameraSettingsError(f"camera setting {name} = {value!r} is not allowed: {allowed}")


def check_capabilities(settings: CameraSettings, caps: Capabilities) -> None:
    """Refuse ``settings`` that the rig config's capability table rules out (before connecting)."""
    if settings.frame_rate_hz not in caps.frame_rates_hz:
        raise _refuse("frame_rate_hz", settings.frame_rate_hz, f"one of {caps.frame_rates_hz}")
    period_s = 1.0 / settings.frame_rate_hz
    if not caps.min_shutter_s <= settings.shutter_s <= period_s:
        raise _refuse(
            "shutter_s", settings.shutter_s, f"{caps.min_shutter_s:g}..{period_s:g} s (one frame period)"
        )
    if (settings.cols, settings.rows) not in [tuple(r) for r in caps.resolutions]:
        raise _refuse("resolution", (settings.cols, settings.rows), f"(cols, rows) one of {caps.resolutions}")
    if settings.bit_depth not in caps.bit_depths:
        raise _refuse("bit_depth", settings.bit_depth, f"one of {caps.bit_depths}")
    if not 1 <= settings.frame_count <= caps.max_frames:
        raise _refuse("frame_count", settings.frame_count, f"1..{caps.max_frames}")
    if settings.trigger_mode not in caps.trigger_modes:
        raise _refuse("trigger_mode", settings.trigger_mode, f"one of {caps.trigger_modes}")
    if settings.trigger_source not in ("external", "software"):
        raise _refuse("trigger_source", settings.trigger_source, "'external' or 'software'")


def check_device_lists(settings: CameraSettings, lists: DeviceLists) -> None:
    """Refuse ``settings`` that the connected camera does not offer."""
    if not any(abs(settings.frame_rate_hz - r) < 1e-6 for r in lists.frame_rates_hz):
        raise _refuse(
            "frame_rate_hz", settings.frame_rate_hz, f"the camera offers {list(lists.frame_rates_hz)}"
        )
    if (settings.cols, settings.rows) not in lists.resolutions:
        raise _refuse(
            "resolution",
            (settings.cols, settings.rows),
            f"the camera offers {list(lists.resolutions)} at this rate",
        )
    if not any(abs(shutter_fps(settings) - f) <= 1e-6 * f for f in lists.shutter_fps):
        raise _refuse(
            "shutter_s", settings.shutter_s, f"the camera offers 1/fps for fps in {list(lists.shutter_fps)}"
        )
    if settings.trigger_mode not in lists.trigger_modes:
        raise _refuse("trigger_mode", settings.trigger_mode, f"the camera offers {list(lists.trigger_modes)}")
    if settings.bit_depth > 8 and lists.max_bit_depth < settings.bit_depth:
        raise _refuse("bit_depth", settings.bit_depth, f"the camera's sensor has {lists.max_bit_depth} bits")


def shutter_fps(settings: CameraSettings) -> float:
    """The shutter as the PDC SDK expresses it: 1 / exposure time."""
    return 1.0 / settings.shutter_s
