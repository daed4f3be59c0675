"""Camera errors: every one is a :class:`foundation.errors.CtcError`, so the CLI prints it as one line."""

from __future__ import annotations

from foundation.errors import CtcError


class CameraError(CtcError):
    """The camera failed, refused a request or answered in a way the driver cannot use."""


class CameraSettingsError(CameraError):
    """Recording settings outside what the rig config or the camera itself offers."""


class CameraTimeoutError(CameraError):
    """The camera did not reach the expected state in time (e.g. no trigger arrived)."""


class CameraStateError(CameraError):
    """A call made in the wrong order (download before recording, trigger before arming...)."""


class PdcUnavailableError(CameraError):
    """The Photron PDC SDK cannot be loaded here (it is a Windows DLL)."""


class PdcError(CameraError):
    """A PDC SDK function returned PDC_FAILED; ``code`` is the SDK's error code."""

    def __init__(self, function: str, code: int, meaning: str) -> None:
        self.function = function
        self.code = code
        super().__init__(f"{function} failed: PDC error {code} ({meaning})")
