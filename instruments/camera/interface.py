"""What a camera recording leaves: the records of :class:`instruments.protocols.Camera`, which every
backend (Photron PDC, simulated) implements.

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

import numpy as np

from instruments.camera.errors import CameraError
from instruments.camera.settings import CameraSettings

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
