"""The camera interface every backend (Photron PDC, simulated) implements.

The life of a recording::

    camera.configure(settings)          # checked against the camera's own lists
    camera.arm()                        # RECREADY: waiting for the trigger
    camera.trigger()                    # only for trigger_source = "software"; else the TTL starts it
    info = camera.wait_recorded(timeout_s=...)
    camera.download(writer.append_frames, chunk_frames=256)   # streamed, never all frames in memory

``stop()`` ends a recording at once (the emergency stop): the camera goes back to LIVE; whatever
it recorded before stays in its memory, an armed camera no longer waits for its trigger.

``download`` hands the sink chunks of frames shaped ``(n, rows, cols)``, dtype uint16, in recording
order; the sink is any callable taking such an array (``RunWriter.append_frames`` is one).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from instruments.camera.errors import CameraError
from instruments.camera.settings import CameraSettings, DeviceLists

FrameSink = Callable[[np.ndarray], object]
"""Receives chunks of frames ``(n, rows, cols)`` uint16."""


@dataclass(frozen=True)
class RecordingInfo:
    """What the camera memory holds after a recording (``PDC_GetMemFrameInfo``)."""

    start_frame: int
    """Camera frame number of the first stored frame (negative before the trigger in centre/end modes)."""
    end_frame: int
    trigger_frame: int
    recorded_frames: int

    @property
    def frame_numbers(self) -> range:
        """Camera frame numbers of the stored frames, in order."""
        return range(self.start_frame, self.start_frame + self.recorded_frames)


def check_recorded(recording: RecordingInfo, settings: CameraSettings) -> RecordingInfo:
    """Refuse a recording that holds fewer frames than ``settings.frame_count``."""
    if recording.recorded_frames < settings.frame_count:
        raise CameraError(
            f"camera memory holds {recording.recorded_frames} frames; "
            f"frame_count = {settings.frame_count} was requested"
        )
    return recording


@runtime_checkable
class Camera(Protocol):
    """A high-speed camera that records into its own memory and is read out afterwards."""

    def device_lists(self) -> DeviceLists:
        """What the connected camera offers (rates, resolutions, shutters, trigger modes)."""
        ...

    def configure(self, settings: CameraSettings) -> None:
        """Apply ``settings`` (rate, shutter, resolution, trigger mode, frame count); camera in LIVE."""
        ...

    def arm(self) -> None:
        """Make the camera wait for its trigger (RECREADY)."""
        ...

    def trigger(self) -> None:
        """Software trigger (only when ``settings.trigger_source == "software"``)."""
        ...

    def wait_recorded(self, timeout_s: float) -> RecordingInfo:
        """Block until the recording ends; :class:`CameraTimeoutError` after ``timeout_s``."""
        ...

    def download(self, sink: FrameSink, chunk_frames: int = 256) -> int:
        """Read the recorded frames out in chunks into ``sink``; returns the number of frames."""
        ...

    def stop(self) -> None:
        """End any recording now and return to LIVE (an armed camera stops waiting for its trigger)."""
        ...

    def close(self) -> None:
        """Release the camera (leaves it in LIVE)."""
        ...
