"""The high-speed camera: interface, settings checks, Photron PDC and simulated backends, MRAW files."""

from instruments.camera.errors import (
    CameraError,
    CameraSettingsError,
    CameraStateError,
    CameraTimeoutError,
    PdcError,
    PdcUnavailableError,
)
from instruments.camera.interface import Camera, FrameSink, RecordingInfo
from instruments.camera.settings import CameraSettings, DeviceLists, check_capabilities, check_device_lists

__all__ = [
    "Camera",
    "CameraError",
    "CameraSettings",
    "CameraSettingsError",
    "CameraStateError",
    "CameraTimeoutError",
    "DeviceLists",
    "FrameSink",
    "PdcError",
    "PdcUnavailableError",
    "RecordingInfo",
    "check_capabilities",
    "check_device_lists",
]
