"""The high-speed camera: interface, settings checks, Photron PDC and simulated backends, MRAW files."""

from foundation.clock import Clock
from foundation.config.camera import Camera as CameraConfig
from instruments.camera.errors import (
    CameraError,
    CameraSettingsError,
    CameraStateError,
    CameraTimeoutError,
    PdcError,
    PdcUnavailableError,
)
from instruments.camera.interface import FrameSink, RecordingInfo
from instruments.camera.settings import CameraSettings, DeviceLists, check_capabilities, check_device_lists
from instruments.protocols import Camera

__all__ = [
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
    "open_camera",
]


def open_camera(config: CameraConfig, *, clock: Clock | None = None, endpoint: str | None = None) -> Camera:
    """The camera backend named by ``config.backend`` (a :class:`foundation.config.camera.Camera`).

    ``photron``: the PDC SDK at ``config.sdk_library`` (Windows), camera at ``config.ip``.
    ``sim``: the simulated camera at ``endpoint`` or ``config.endpoint`` (must be ``tcp://HOST:PORT``;
    the CLI resolves ``sim://camera`` to the in-process simulator's address).
    """
    if config.backend == "photron":
        from instruments.camera.photron import PhotronCamera

        return PhotronCamera.open(config, clock=clock)
    from instruments.camera.simulated import SimulatedCamera

    return SimulatedCamera.connect(
        endpoint or config.endpoint, clock=clock, timeout_s=config.connect_timeout_s
    )
