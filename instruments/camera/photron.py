"""Photron FASTCAM (SA1.1) backend through the PDC SDK, with ctypes.

The call sequence follows a production driver tested on an SA1.1 (EPICS ADPhotron; ``docs/protocols.md``):

1. ``PDC_Init``; ``PDC_DetectDevice(GigE, [ip], 1, normal)``; ``PDC_OpenDevice``.
2. In LIVE: record rate, resolution, shutter, each checked against the camera's own list
   (``PDC_Get...List``; the resolution list depends on the rate, so it is read after setting the rate);
   the external input (trigger) and outputs (exposure pulse, and the start pulse when the camera is
   the sync master); the trigger mode last (it may only change in LIVE).
3. ``PDC_SetRecReady`` -> RECREADY (+ ``PDC_SetEndless`` for centre/end/manual modes) ; the TTL (or
   ``PDC_TriggerIn``) -> REC; ``PDC_GetStatus`` is polled until the recording ends.
4. ``PDC_SetStatus(PLAYBACK)``; ``PDC_GetMemFrameInfo``; ``PDC_GetMemResolution`` (the transfer
   buffers are sized from what the memory holds, never from the request); a pipelined download as in
   EPICS ADPhotron: ``PDC_GetMemImageDataStart`` of the next frame is issued as soon as
   ``PDC_GetMemImageDataEnd`` has delivered the current one, so the camera's transfer of frame k+1
   overlaps the host's handling of frame k (readout is far slower than recording).

Identity (read when connecting): ``PDC_GetDeviceCode`` and ``PDC_GetVersion``. ``PDC_IsFunction``
failing with error 21 (``PDC_ERROR_NOT_SUPPORTED``) means the function is not supported, as ADPhotron
treats it; the sensor's bit depth then comes from the rig config (:attr:`PhotronCamera.verified`
records which).

Every SDK function returns 1 on success and 0 on failure, with the error code written through its
last pointer argument: :meth:`PhotronCamera._call` turns every failure into a :class:`PdcError`
naming the function, the code and its meaning.

The SDK is a Windows DLL; :func:`load_pdc_library` says so plainly anywhere else.
"""

from __future__ import annotations

import ctypes
import logging
import socket
import sys
from dataclasses import asdict
from typing import Any

import numpy as np

from foundation.clock import Clock, SystemClock
from foundation.config.camera import Camera as CameraConfig
from instruments.camera import pdc
from instruments.camera.errors import (
    CameraError,
    CameraSettingsError,
    CameraStateError,
    CameraTimeoutError,
    PdcError,
    PdcUnavailableError,
)
from instruments.camera.interface import FrameSink, RecordingInfo, check_recorded
from instruments.camera.settings import CameraSettings, DeviceLists, check_device_lists, shutter_fps

log = logging.getLogger(__name__)

ENDLESS_MODES = ("center", "end", "manual")
"""Trigger modes that need ``PDC_SetEndless`` after ``PDC_SetRecReady``."""
ENDLESS_DELAY_S = 0.1
"""Pause between ``PDC_SetRecReady`` and ``PDC_SetEndless`` (a production driver needs one)."""


def load_pdc_library(path: str = "PDCLIB.dll") -> Any:
    """Load Photron's PDC SDK. Raises :class:`PdcUnavailableError` off Windows or when it is missing."""
    if sys.platform != "win32":
        raise PdcUnavailableError(
            "camera.backend = 'photron' needs Windows with Photron's PDC SDK (PDCLIB.dll); "
            f"this is {sys.platform}. "
            "Use camera.backend = 'sim', or record with Photron's software and run 'ctc import-mraw'."
        )
    try:
        return ctypes.WinDLL(path)  # type: ignore[attr-defined]
    except OSError as exc:
        raise PdcUnavailableError(
            f"cannot load the Photron PDC SDK from camera.sdk_library = {path!r} ({exc}); install PDCLIB "
            "(Photron's SDK, Windows only) and give the full path to PDCLIB.dll"
        ) from exc


def ip_host_order(ip: str) -> int:
    """An IPv4 address as the SDK wants it: an integer in host byte order (192.168.0.10 -> 0xC0A8000A)."""
    try:
        return int.from_bytes(socket.inet_aton(ip), "big")
    except OSError as exc:
        raise CameraError(f"camera.ip = {ip!r} is not an IPv4 address") from exc


class PhotronCamera:
    """A Photron camera driven through a loaded PDC library object (``lib``).

    ``lib`` is what :func:`load_pdc_library` returns; tests hand in a mock with the same functions.
    ``clock`` paces status polling; ``state_timeout_s`` bounds every wait for a status change other
    than the recording itself (which :meth:`wait_recorded` bounds).
    """

    def __init__(
        self,
        lib: Any,
        config: CameraConfig,
        *,
        clock: Clock | None = None,
        poll_interval_s: float = 0.05,
        state_timeout_s: float = 5.0,
    ) -> None:
        self._lib = lib
        self._config = config
        self._clock = clock or SystemClock()
        self._poll_s = poll_interval_s
        self._state_timeout_s = state_timeout_s
        self._dev: int | None = None
        self._settings: CameraSettings | None = None
        self._recording: RecordingInfo | None = None
        self._memory_shape: tuple[int, int] | None = None
        self.device_code: int | None = None
        """``PDC_GetDeviceCode`` as the camera answered (e.g. the SA1.1's model code)."""
        self.version: int | None = None
        """``PDC_GetVersion`` (child 0) as the camera answered."""
        self.verified: dict[str, bool] = {}
        """What the driver checked on the camera itself: ``bit_depth_from_camera`` is False when the
        camera has no bit-depth function and the config's largest bit depth was taken."""

    @classmethod
    def open(cls, config: CameraConfig, *, clock: Clock | None = None) -> PhotronCamera:
        """Load the SDK named in the config and connect to the camera at ``config.ip``."""
        camera = cls(load_pdc_library(config.sdk_library), config, clock=clock)
        camera.connect()
        return camera

    # -- the SDK call wrapper --------------------------------------------------------------------
    def _call(self, name: str, *args: Any) -> None:
        error = ctypes.c_uint32(0)
        function = getattr(self._lib, name)
        result = function(*args, ctypes.byref(error))
        if result != pdc.SUCCEEDED:
            raise PdcError(name, int(error.value), pdc.error_meaning(int(error.value)))

    def _list(self, name: str, *args: Any) -> list[int]:
        size = ctypes.c_uint32(0)
        values = (ctypes.c_uint32 * pdc.MAX_LIST_NUMBER)()
        self._call(name, *args, ctypes.byref(size), values)
        return [int(v) for v in values[: min(int(size.value), pdc.MAX_LIST_NUMBER)]]

    @property
    def device_no(self) -> int:
        if self._dev is None:
            raise CameraStateError("the Photron camera is not connected (call connect first)")
        return self._dev

    # -- connection ------------------------------------------------------------------------------
    def connect(self) -> None:
        """``PDC_Init``, ``PDC_DetectDevice`` at the configured IP, ``PDC_OpenDevice``."""
        try:
            self._call("PDC_Init")
        except PdcError as exc:
            if exc.code != 7:  # 7 = already initialised in this process: fine
                raise
        ip_list = (ctypes.c_uint32 * pdc.MAX_DEVICE)()
        ip_list[0] = ip_host_order(self._config.ip)
        detected = pdc.DetectNumInfo()
        self._call(
            "PDC_DetectDevice", pdc.INTTYPE_G_ETHER, ip_list, 1, pdc.DETECT_NORMAL, ctypes.byref(detected)
        )
        if detected.m_nDeviceNum < 1:
            raise CameraError(
                f"no Photron camera answered at camera.ip = {self._config.ip} "
                "(check the GigE link and the IP)"
            )
        device = ctypes.c_uint32(0)
        self._call("PDC_OpenDevice", ctypes.byref(detected.m_DetectInfo[0]), ctypes.byref(device))
        self._dev = int(device.value)
        code, version = ctypes.c_uint32(0), ctypes.c_uint32(0)
        self._call("PDC_GetDeviceCode", self._dev, ctypes.byref(code))
        self._call("PDC_GetVersion", self._dev, 0, ctypes.byref(version))
        self.device_code, self.version = int(code.value), int(version.value)
        log.info(
            "Photron camera opened at %s (device %d, code 0x%X, version %d)",
            self._config.ip,
            self._dev,
            self.device_code,
            self.version,
        )

    def identity(self) -> dict[str, object]:
        """The camera as it answered: IP, device code, version, and what was verified on it."""
        return {
            "ip": self._config.ip,
            "device_code": self.device_code,
            "version": self.version,
            "verified": dict(self.verified),
            "settings": None if self._settings is None else asdict(self._settings),
        }

    def close(self) -> None:
        """Back to LIVE and ``PDC_CloseDevice``."""
        if self._dev is None:
            return
        try:
            self._call("PDC_SetStatus", self._dev, pdc.STATUS_LIVE)
        finally:
            self.disconnect()

    def disconnect(self) -> None:
        """``PDC_CloseDevice`` alone: the camera's status is left as it is (a read-only session)."""
        if self._dev is None:
            return
        dev, self._dev = self._dev, None
        self._call("PDC_CloseDevice", dev)

    # -- status ----------------------------------------------------------------------------------
    def status(self) -> int:
        """``PDC_GetStatus``: one of the ``pdc.STATUS_*`` values."""
        value = ctypes.c_uint32(0)
        self._call("PDC_GetStatus", self.device_no, ctypes.byref(value))
        return int(value.value)

    def _wait_status(self, wanted: tuple[int, ...], timeout_s: float, what: str) -> int:
        deadline = self._clock.now() + timeout_s
        while True:
            status = self.status()
            if status in wanted:
                return status
            if self._clock.now() >= deadline:
                names = "/".join(pdc.STATUS_NAMES.get(s, hex(s)) for s in wanted)
                raise CameraTimeoutError(
                    f"{what}: camera status is {pdc.STATUS_NAMES.get(status, hex(status))} "
                    f"after {timeout_s:g} s "
                    f"(expected {names})"
                )
            self._clock.sleep(self._poll_s)

    def _set_status(self, status: int) -> None:
        self._call("PDC_SetStatus", self.device_no, status)
        self._wait_status((status,), self._state_timeout_s, f"PDC_SetStatus({pdc.STATUS_NAMES[status]})")

    # -- configuration ---------------------------------------------------------------------------
    def device_lists(self) -> DeviceLists:
        """The camera's own lists at its current record rate."""
        dev = self.device_no
        rates = self._list("PDC_GetRecordRateList", dev, pdc.CHILD_NO)
        resolutions = self._list("PDC_GetResolutionList", dev, pdc.CHILD_NO)
        shutters = self._list("PDC_GetShutterSpeedFpsList", dev, pdc.CHILD_NO)
        modes = self._list("PDC_GetTriggerModeList", dev)
        out_port = self._config.exposure_out_port
        outs = {out_port: tuple(self._list("PDC_GetExternalOutModeList", dev, out_port))}
        return DeviceLists(
            frame_rates_hz=tuple(float(r) for r in rates),
            resolutions=tuple((r >> 16, r & 0xFFFF) for r in resolutions),
            shutter_fps=tuple(float(s) for s in shutters),
            trigger_modes=tuple(pdc.TRIGGER_NAMES[m] for m in modes if m in pdc.TRIGGER_NAMES),
            max_bit_depth=self.max_bit_depth(),
            external_out_modes=outs,
        )

    def max_bit_depth(self) -> int:
        """The sensor's bit depth (``PDC_GetMaxBitDepth`` where the camera offers it).

        The header declares the output as ``char *``, the SDK manual as ``unsigned long *``: a zeroed
        32-bit buffer reads right either way (one byte written on a little-endian machine, or four).
        A camera without the function (``PDC_IsFunction`` answers 'not supported', or fails with
        error 21, as the SA1.1 does) is taken at the rig config's largest bit depth, and
        ``verified["bit_depth_from_camera"]`` is False.
        """
        if not self.is_function(pdc.EXIST_BITDEPTH):
            self.verified["bit_depth_from_camera"] = False
            depth_from_config = max(self._config.capabilities.bit_depths)
            log.info("camera has no bit-depth function: %d bits from the rig config", depth_from_config)
            return depth_from_config
        depth = ctypes.c_uint32(0)
        self._call("PDC_GetMaxBitDepth", self.device_no, pdc.CHILD_NO, ctypes.byref(depth))
        self.verified["bit_depth_from_camera"] = True
        return int(depth.value) & 0xFF

    def is_function(self, function: int) -> bool:
        """``PDC_IsFunction``: False when the camera says 'not supported' or fails with error 21."""
        flag = ctypes.c_char(b"\x00")
        try:
            self._call("PDC_IsFunction", self.device_no, pdc.CHILD_NO, function, ctypes.byref(flag))
        except PdcError as exc:
            if exc.code == pdc.ERROR_NOT_SUPPORTED:
                return False
            raise
        return flag.value[0] == pdc.EXIST_SUPPORTED

    def configure(self, settings: CameraSettings) -> None:
        """Apply ``settings`` in LIVE status, each value checked against the camera's lists first."""
        dev = self.device_no
        self._set_status(pdc.STATUS_LIVE)
        rates = [float(r) for r in self._list("PDC_GetRecordRateList", dev, pdc.CHILD_NO)]
        _check_in("frame_rate_hz", settings.frame_rate_hz, rates)
        self._call("PDC_SetRecordRate", dev, pdc.CHILD_NO, int(round(settings.frame_rate_hz)))
        lists = self.device_lists()  # resolutions and shutters depend on the rate just set
        check_device_lists(settings, lists)
        self._call("PDC_SetResolution", dev, pdc.CHILD_NO, settings.cols, settings.rows)
        self._call("PDC_SetShutterSpeedFps", dev, pdc.CHILD_NO, int(round(shutter_fps(settings))))
        self._configure_io(settings, lists)
        after_frames = settings.frame_count if settings.trigger_mode == "manual" else 0
        self._call("PDC_SetTriggerMode", dev, pdc.TRIGGER_MODES[settings.trigger_mode], after_frames, 0, 0)
        self._settings = settings
        self._recording = None
        log.info("Photron configured: %s", settings)

    def _configure_io(self, settings: CameraSettings, lists: DeviceLists) -> None:
        dev, cfg = self.device_no, self._config
        if settings.trigger_source == "external":
            edge = pdc.EXT_IN_TRIGGER_POSI if cfg.trigger_edge == "rising" else pdc.EXT_IN_TRIGGER_NEGA
            self._call("PDC_SetExternalInMode", dev, cfg.trigger_in_port, edge)
        offered = lists.external_out_modes.get(cfg.exposure_out_port, ())
        if pdc.EXT_OUT_EXPOSE_POSI not in offered:
            raise CameraError(
                f"camera.exposure_out_port = {cfg.exposure_out_port} does not offer the exposure pulse "
                f"(EXPOSE_POSI 0x0D); it offers {[hex(m) for m in offered]}"
            )
        self._call("PDC_SetExternalOutMode", dev, cfg.exposure_out_port, pdc.EXT_OUT_EXPOSE_POSI)
        if cfg.sync_master == "camera":
            start_modes = self._list("PDC_GetExternalOutModeList", dev, cfg.start_out_port)
            if pdc.EXT_OUT_TRIGGER_POSI not in start_modes:
                raise CameraError(
                    f"camera.start_out_port = {cfg.start_out_port} cannot give the trigger pulse "
                    "that starts the DAQ "
                    f"(TRIGGER_POSI 0x05); it offers {[hex(m) for m in start_modes]}"
                )
            self._call("PDC_SetExternalOutMode", dev, cfg.start_out_port, pdc.EXT_OUT_TRIGGER_POSI)

    # -- recording -------------------------------------------------------------------------------
    def _require_settings(self) -> CameraSettings:
        if self._settings is None:
            raise CameraStateError("the camera is not configured (call configure first)")
        return self._settings

    def arm(self) -> None:
        """``PDC_SetRecReady`` (and ``PDC_SetEndless`` for centre/end/manual) and wait for it."""
        settings = self._require_settings()
        dev = self.device_no
        self._call("PDC_SetRecReady", dev)
        self._wait_status((pdc.STATUS_RECREADY,), self._state_timeout_s, "PDC_SetRecReady")
        if settings.trigger_mode in ENDLESS_MODES:
            self._clock.sleep(ENDLESS_DELAY_S)
            self._call("PDC_SetEndless", dev)
            self._wait_status((pdc.STATUS_ENDLESS,), self._state_timeout_s, "PDC_SetEndless")

    def trigger(self) -> None:
        """``PDC_TriggerIn``: a software trigger (refused when the TTL is meant to trigger)."""
        if self._require_settings().trigger_source != "software":
            raise CameraStateError(
                "trigger_source = 'external': the TTL at the trigger input starts the recording"
            )
        self._call("PDC_TriggerIn", self.device_no)

    def stop(self) -> None:
        """``PDC_SetStatus(LIVE)``: ends a recording (or an armed wait for the trigger) at once."""
        self._set_status(pdc.STATUS_LIVE)
        log.info("Photron camera: recording stopped (LIVE)")

    def wait_recorded(self, timeout_s: float) -> RecordingInfo:
        """Poll until the recording ends, then switch to PLAYBACK and read the memory's frame info."""
        settings = self._require_settings()
        busy = (pdc.STATUS_RECREADY, pdc.STATUS_ENDLESS, pdc.STATUS_REC)
        deadline = self._clock.now() + timeout_s
        while (status := self.status()) in busy:
            if self._clock.now() >= deadline:
                hint = " (no trigger arrived)" if status in (pdc.STATUS_RECREADY, pdc.STATUS_ENDLESS) else ""
                raise CameraTimeoutError(
                    f"recording not finished after {timeout_s:g} s: status {pdc.STATUS_NAMES[status]}{hint}"
                )
            self._clock.sleep(self._poll_s)
        self._set_status(pdc.STATUS_PLAYBACK)
        info = pdc.FrameInfo()
        self._call("PDC_GetMemFrameInfo", self.device_no, pdc.CHILD_NO, ctypes.byref(info))
        recording = RecordingInfo(
            start_frame=int(info.m_nStart),
            end_frame=int(info.m_nEnd),
            trigger_frame=int(info.m_nTrigger),
            recorded_frames=int(info.m_nRecordedFrames),
        )
        check_recorded(recording, settings)
        width, height = ctypes.c_uint32(0), ctypes.c_uint32(0)
        self._call(
            "PDC_GetMemResolution", self.device_no, pdc.CHILD_NO, ctypes.byref(width), ctypes.byref(height)
        )
        memory_shape = (int(height.value), int(width.value))
        if memory_shape != (settings.rows, settings.cols):
            raise CameraError(
                f"the camera memory holds {width.value}x{height.value} frames, not the "
                f"{settings.cols}x{settings.rows} configured: nothing downloaded"
            )
        self._memory_shape = memory_shape
        self._recording = recording
        return recording

    def frames_to_read(self) -> range:
        """Camera frame numbers that :meth:`download` reads: ``frame_count`` frames around the trigger."""
        settings = self._require_settings()
        if self._recording is None:
            raise CameraStateError("nothing recorded yet (call wait_recorded first)")
        rec = self._recording
        n = settings.frame_count
        if settings.trigger_mode == "end":
            first = rec.end_frame - n + 1
        elif settings.trigger_mode == "center":
            first = max(rec.start_frame, rec.trigger_frame - n // 2)
        else:  # start, manual: from the trigger on
            first = max(rec.start_frame, rec.trigger_frame)
        return range(first, first + n)

    def download(self, sink: FrameSink, chunk_frames: int = 256) -> int:
        """Pipelined readout into chunks of ``chunk_frames`` handed to ``sink`` (uint16).

        Two transfer buffers of the memory's resolution alternate: ``PDC_GetMemImageDataStart`` of
        frame k+1 is issued right after ``PDC_GetMemImageDataEnd`` of frame k, so the camera transfers
        while frame k is converted and full chunks go to the sink. An error never leaves a transfer
        outstanding: the pending one is ended first.
        """
        settings = self._require_settings()
        frames = self.frames_to_read()
        if self._memory_shape is None:
            raise CameraStateError("nothing recorded yet (call wait_recorded first)")
        transfer_bits = 8 if settings.bit_depth == 8 else 16
        dtype = np.uint8 if transfer_bits == 8 else np.uint16
        chunk_frames = max(1, int(chunk_frames))
        slots = np.zeros((2, *self._memory_shape), dtype=dtype)
        dev = self.device_no
        pending: int | None = None

        def start(k: int) -> None:
            nonlocal pending
            slot = slots[k % 2].ctypes.data_as(ctypes.c_void_p)
            self._call("PDC_GetMemImageDataStart", dev, pdc.CHILD_NO, frames[k], transfer_bits, slot)
            pending = k

        def end(k: int) -> None:
            nonlocal pending
            pending = None
            slot = slots[k % 2].ctypes.data_as(ctypes.c_void_p)
            self._call("PDC_GetMemImageDataEnd", dev, pdc.CHILD_NO, transfer_bits, slot)

        done = 0
        try:
            if len(frames):
                start(0)
            for first in range(0, len(frames), chunk_frames):
                count = min(chunk_frames, len(frames) - first)
                chunk = np.empty((count, *self._memory_shape), dtype=np.uint16)
                for i in range(count):
                    k = first + i
                    end(k)
                    if k + 1 < len(frames):
                        start(k + 1)
                    chunk[i] = slots[k % 2]
                sink(chunk)
                done += count
        finally:
            if pending is not None:
                try:
                    end(pending)
                except PdcError as exc:
                    log.error("ending the outstanding frame transfer failed: %s", exc)
        log.info("downloaded %d frames", done)
        return done


def _check_in(name: str, value: float, offered: list[float]) -> None:
    if not any(abs(value - o) < 1e-6 for o in offered):
        raise CameraSettingsError(
            f"camera setting {name} = {value!r} is not allowed: the camera offers {offered}"
        )
