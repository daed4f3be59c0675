"""The simulated-camera backend: the :class:`~instruments.protocols.Camera` interface over simlink.

The simulated camera (``sim/camera_server.py``) is to this client what the PDC SDK is to the Photron
backend: this module knows only the ``camera.*`` simlink methods, never the simulator's code. The
server's errors come back as :class:`SimLinkError` and are raised here as :class:`CameraError`.
"""

from __future__ import annotations

import logging
from dataclasses import asdict
from typing import Any

import numpy as np

from foundation.clock import Clock, SystemClock
from foundation.simlink import SimLinkClient, SimLinkError
from instruments.camera.errors import CameraError, CameraStateError, CameraTimeoutError
from instruments.camera.interface import FrameSink, RecordingInfo, check_recorded
from instruments.camera.settings import CameraSettings, DeviceLists, check_device_lists

log = logging.getLogger(__name__)

READ_TIMEOUT_S = 120.0
"""Real seconds one ``camera.read`` may take: the simulator renders the chunk's frames when it is read,
which on the loaded 2-core machine took longer than the 5-10 s wire timeout. A simulator that died
closes the link, which is noticed at once; this bounds only a simulator that hangs."""


def parse_endpoint(endpoint: str) -> tuple[str, int]:
    """``tcp://127.0.0.1:PORT`` -> (host, port)."""
    if not endpoint.startswith("tcp://"):
        raise CameraError(f"camera.endpoint = {endpoint!r}: expected tcp://HOST:PORT of a running simulator")
    host, _, port = endpoint[len("tcp://") :].rpartition(":")
    if not host or not port.isdigit():
        raise CameraError(f"camera.endpoint = {endpoint!r}: expected tcp://HOST:PORT")
    return host, int(port)


class SimulatedCamera:
    """Drive the simulated camera through a :class:`SimLinkClient`."""

    def __init__(
        self, client: SimLinkClient, *, clock: Clock | None = None, poll_interval_s: float = 0.01
    ) -> None:
        self._client = client
        self._clock = clock or SystemClock()
        self._poll_s = poll_interval_s
        self._settings: CameraSettings | None = None
        self._recording: RecordingInfo | None = None

    @classmethod
    def connect(cls, endpoint: str, *, clock: Clock | None = None, timeout_s: float = 5.0) -> SimulatedCamera:
        """Connect to the simulator at ``tcp://HOST:PORT``."""
        host, port = parse_endpoint(endpoint)
        try:
            client = SimLinkClient(host, port, timeout_s=timeout_s)
        except OSError as exc:
            raise CameraError(f"no simulated camera at {endpoint}: {exc}") from exc
        return cls(client, clock=clock)

    def _call(
        self, method: str, params: dict[str, Any] | None = None, timeout_s: float | None = None
    ) -> tuple[Any, bytes]:
        try:
            return self._client.call(method, params, timeout_s=timeout_s)
        except SimLinkError as exc:
            raise CameraError(f"simulated camera {method}: {exc}") from exc

    def _require_settings(self) -> CameraSettings:
        if self._settings is None:
            raise CameraStateError("the camera is not configured (call configure first)")
        return self._settings

    def status(self) -> str:
        return str(self._call("camera.status")[0]["status"])

    def identity(self) -> dict[str, object]:
        """The simulated camera has no device code or firmware: it says what it is and its settings."""
        return {
            "simulated": True,
            "settings": None if self._settings is None else asdict(self._settings),
        }

    def device_lists(self) -> DeviceLists:
        lists = self._call("camera.lists")[0]
        return DeviceLists(
            frame_rates_hz=tuple(float(r) for r in lists["frame_rates_hz"]),
            resolutions=tuple((int(c), int(r)) for c, r in lists["resolutions"]),
            shutter_fps=tuple(float(f) for f in lists["shutter_fps"]),
            trigger_modes=tuple(lists["trigger_modes"]),
            max_bit_depth=int(lists["max_bit_depth"]),
        )

    def configure(self, settings: CameraSettings) -> None:
        check_device_lists(settings, self.device_lists())
        if self.status() != "LIVE":
            self._call("camera.set_status", {"status": "LIVE"})
        self._call("camera.configure", settings.as_attrs())
        self._settings = settings
        self._recording = None

    def arm(self) -> None:
        self._require_settings()
        self._call("camera.arm")

    def trigger(self) -> None:
        if self._require_settings().trigger_source != "software":
            raise CameraStateError(
                "trigger_source = 'external': the TTL at the trigger input starts the recording"
            )
        self._call("camera.trigger")

    def wait_recorded(self, timeout_s: float) -> RecordingInfo:
        settings = self._require_settings()
        deadline = self._clock.now() + timeout_s
        while (status := self.status()) in ("RECREADY", "REC"):
            if self._clock.now() >= deadline:
                hint = " (no trigger arrived)" if status == "RECREADY" else ""
                raise CameraTimeoutError(
                    f"recording not finished after {timeout_s:g} s: status {status}{hint}"
                )
            self._clock.sleep(self._poll_s)
        self._call("camera.set_status", {"status": "PLAYBACK"})
        info = self._call("camera.frame_info")[0]
        rec = RecordingInfo(int(info["start"]), int(info["end"]), int(info["trigger"]), int(info["recorded"]))
        check_recorded(rec, settings)
        self._recording = rec
        return rec

    def download(self, sink: FrameSink, chunk_frames: int = 256) -> int:
        settings = self._require_settings()
        if self._recording is None:
            raise CameraStateError("nothing recorded yet (call wait_recorded first)")
        first = self._recording.trigger_frame
        shape = (settings.rows, settings.cols)
        done = 0
        while done < settings.frame_count:
            count = min(int(chunk_frames), settings.frame_count - done)
            _, payload = self._call("camera.read", {"first": first + done, "count": count}, READ_TIMEOUT_S)
            expected = count * shape[0] * shape[1] * 2
            if len(payload) != expected:
                raise CameraError(
                    f"simulated camera sent {len(payload)} bytes for {count} frames, expected {expected}"
                )
            sink(np.frombuffer(payload, dtype="<u2").reshape(count, *shape).astype(np.uint16, copy=False))
            done += count
        return done

    def stop(self) -> None:
        """End any recording now (``camera.stop``); the camera returns to LIVE."""
        self._call("camera.stop")
        self._recording = None

    def close(self) -> None:
        try:
            if self.status() != "LIVE":
                self._call("camera.set_status", {"status": "LIVE"})
        finally:
            self.disconnect()

    def disconnect(self) -> None:
        """Close the link alone: the camera's status is left as it is (a read-only session)."""
        self._client.close()
