"""A simulated PDCLIB: Photron's PDC SDK call convention over a :class:`SimCamera`, with readout timing.

Written from the PDC headers' declarations (``PDCFUNC.h``, ``PDCVALUE.h``, ``PDCERROR.h`` as vendored
in EPICS areaDetector ADPhotron), never from the driver: every function returns 1 (``PDC_SUCCEEDED``)
or 0 (``PDC_FAILED``) and writes an error code through its last argument, a ``ctypes.byref``; outputs
are written through the ``byref``/array arguments the caller passes, as the DLL writes into the
caller's memory. It answers like an SA1.1 where a driver can tell: ``PDC_IsFunction`` of the bit-depth
function fails with error 21 (not supported), trigger modes START and MANUAL, a status machine of
LIVE / RECREADY / ENDLESS / REC / PLAYBACK.

Readout timing (:class:`ReadoutTiming`): the camera sends one frame at a time over its link, each
taking ``latency_s + bytes / link_bytes_per_s`` of real time (a wire property, like the serial
timeouts). ``PDC_GetMemImageData`` blocks for it; ``PDC_GetMemImageDataStart`` starts it and returns
at once, ``PDC_GetMemImageDataEnd`` waits for it to finish and only then writes the frame into the
buffer: the host's work between the two overlaps the transfer. The defaults (1 ms per request, 80 MB/s
on Gigabit Ethernet) are assumed, not measured on an SA1.1.
"""

from __future__ import annotations

import ctypes
import re
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.camera_server import SimCamera

SUCCEEDED, FAILED = 1, 0
STATUS_CODES = {"LIVE": 0x00, "PLAYBACK": 0x01, "RECREADY": 0x02, "ENDLESS": 0x04, "REC": 0x08}
TRIGGER_CODES = {"start": 0 << 24, "manual": 4 << 24}
EXTERNAL_OUT_MODES = (0x01, 0x05, 0x0D)
"""SYNC_POSI, TRIGGER_POSI, EXPOSE_POSI."""
EXIST_BITDEPTH = 35
DEVICE_CODE_SA1 = 0x07
"""``PDC_DEVTYPE_FCAM_SA1`` (PDCDEV.h): the device code this simulated camera reports."""
VERSION = 100
"""What ``PDC_GetVersion`` reports."""

ERROR_NOT_SUPPORTED = 21
ERROR_ILLEGAL_VALUE = 5
ERROR_NO_TRANSFER = 14
"""``PDC_GetMemImageDataEnd`` without a transfer started: a mode error."""


@dataclass(frozen=True)
class ReadoutTiming:
    """Time the camera takes to send one frame: ``latency_s + nbytes / link_bytes_per_s``."""

    latency_s: float = 1.0e-3
    link_bytes_per_s: float = 80.0e6

    def frame_s(self, nbytes: int) -> float:
        return self.latency_s + nbytes / self.link_bytes_per_s


class PdcError(Exception):
    """A simulated SDK failure with its PDC error code."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


def _out(ref: Any) -> Any:
    """The object a ``ctypes.byref`` points at (what the DLL writes through)."""
    return ref._obj


class SimPdcLibrary:
    """The PDC functions the camera driver calls, each with the SDK's calling convention."""

    def __init__(self, camera: SimCamera, timing: ReadoutTiming | None = None, memory_frames: int = 1000):
        self.camera = camera
        self.timing = timing or ReadoutTiming()
        self.memory_frames = memory_frames
        """Frames a START-mode recording stores (MANUAL mode stores its ``nAFrames``)."""
        self._pending: tuple[int, int, float, bytes] | None = None  # bits, address, ready at, frame
        self._link_free_at = 0.0
        self._settings: dict[str, Any] = {
            "frame_rate_hz": 1000.0,
            "cols": 256,
            "rows": 256,
            "shutter_s": 1e-3,
            "trigger_mode": "start",
            "frame_count": 1,
        }
        self._endless = False
        for name in dir(self):
            if name.startswith("_pdc_"):
                setattr(self, "PDC_" + name[5:], self._sdk(getattr(self, name)))

    @staticmethod
    def _sdk(handler: Any) -> Any:
        def call(*args: Any) -> int:
            error = _out(args[-1])
            try:
                handler(*args[:-1])
            except PdcError as exc:
                error.value = exc.code
                return FAILED
            except RuntimeError as exc:  # SimCamera's "PDC error N: ..."
                match = re.search(r"PDC error (\d+)", str(exc))
                error.value = int(match.group(1)) if match else 0
                return FAILED
            return SUCCEEDED

        return call

    @staticmethod
    def _fill(size_ref: Any, array: Any, values: list[int]) -> None:
        _out(size_ref).value = len(values)
        for i, value in enumerate(values):
            array[i] = value

    # -- connection and identity -----------------------------------------------------------------
    def _pdc_Init(self) -> None:
        pass

    def _pdc_DetectDevice(self, interface: int, ip_list: Any, count: int, mode: int, info_ref: Any) -> None:
        info = _out(info_ref)
        info.m_nDeviceNum = 1
        info.m_DetectInfo[0].m_nDeviceCode = DEVICE_CODE_SA1
        info.m_DetectInfo[0].m_nTmpDeviceNo = ip_list[0]
        info.m_DetectInfo[0].m_nInterfaceCode = interface

    def _pdc_OpenDevice(self, detect_ref: Any, device_ref: Any) -> None:
        _out(device_ref).value = 1

    def _pdc_CloseDevice(self, dev: int) -> None:
        pass

    def _pdc_GetDeviceCode(self, dev: int, code_ref: Any) -> None:
        _out(code_ref).value = DEVICE_CODE_SA1

    def _pdc_GetVersion(self, dev: int, child: int, version_ref: Any) -> None:
        _out(version_ref).value = VERSION

    def _pdc_IsFunction(self, dev: int, child: int, function: int, flag_ref: Any) -> None:
        raise PdcError(ERROR_NOT_SUPPORTED)  # the SA1.1 answers no function query, bit depth included

    # -- status ----------------------------------------------------------------------------------
    def _pdc_GetStatus(self, dev: int, status_ref: Any) -> None:
        status = self.camera.status()
        if status == "RECREADY" and self._endless:
            status = "ENDLESS"
        _out(status_ref).value = STATUS_CODES[status]

    def _pdc_SetStatus(self, dev: int, status: int) -> None:
        names = {code: name for name, code in STATUS_CODES.items()}
        self._endless = False
        self.camera.set_status(names.get(status, "?"))

    # -- lists and settings ----------------------------------------------------------------------
    def _pdc_GetRecordRateList(self, dev: int, child: int, size: Any, array: Any) -> None:
        self._fill(size, array, [int(r) for r in self.camera.lists.frame_rates_hz])

    def _pdc_GetResolutionList(self, dev: int, child: int, size: Any, array: Any) -> None:
        self._fill(size, array, [(c << 16) | r for c, r in self.camera.lists.resolutions])

    def _pdc_GetShutterSpeedFpsList(self, dev: int, child: int, size: Any, array: Any) -> None:
        rate = self._settings["frame_rate_hz"]
        self._fill(size, array, [int(f) for f in self.camera.lists.shutter_fps if f >= rate])

    def _pdc_GetTriggerModeList(self, dev: int, size: Any, array: Any) -> None:
        self._fill(size, array, [TRIGGER_CODES[m] for m in self.camera.lists.trigger_modes])

    def _pdc_GetExternalOutModeList(self, dev: int, port: int, size: Any, array: Any) -> None:
        self._fill(size, array, list(EXTERNAL_OUT_MODES))

    def _pdc_SetRecordRate(self, dev: int, child: int, rate: int) -> None:
        self._settings["frame_rate_hz"] = float(rate)

    def _pdc_SetResolution(self, dev: int, child: int, width: int, height: int) -> None:
        self._settings.update(cols=int(width), rows=int(height))

    def _pdc_SetShutterSpeedFps(self, dev: int, child: int, fps: int) -> None:
        self._settings["shutter_s"] = 1.0 / fps

    def _pdc_SetExternalInMode(self, dev: int, port: int, mode: int) -> None:
        pass

    def _pdc_SetExternalOutMode(self, dev: int, port: int, mode: int) -> None:
        if mode not in EXTERNAL_OUT_MODES:
            raise PdcError(ERROR_ILLEGAL_VALUE)

    def _pdc_SetTriggerMode(self, dev: int, mode: int, after: int, random: int, count: int) -> None:
        names = {code: name for name, code in TRIGGER_CODES.items()}
        if mode not in names:
            raise PdcError(ERROR_NOT_SUPPORTED)
        frames = int(after) if names[mode] == "manual" else self.memory_frames
        self._settings.update(trigger_mode=names[mode], frame_count=frames)

    # -- recording -------------------------------------------------------------------------------
    def _pdc_SetRecReady(self, dev: int) -> None:
        self.camera.configure({**self._settings, "bit_depth": self.camera.lists.max_bit_depth})
        self.camera.arm()

    def _pdc_SetEndless(self, dev: int) -> None:
        self._endless = True

    def _pdc_TriggerIn(self, dev: int) -> None:
        self._endless = False
        self.camera.trigger()

    # -- memory ----------------------------------------------------------------------------------
    def _pdc_GetMemFrameInfo(self, dev: int, child: int, info_ref: Any) -> None:
        found = self.camera.frame_info()
        info = _out(info_ref)
        info.m_nStart, info.m_nEnd = found["start"], found["end"]
        info.m_nTrigger, info.m_nRecordedFrames = found["trigger"], found["recorded"]

    def _pdc_GetMemResolution(self, dev: int, child: int, width_ref: Any, height_ref: Any) -> None:
        rows, cols = self.camera.frame_shape or (0, 0)
        _out(width_ref).value, _out(height_ref).value = cols, rows

    def _frame_bytes(self, frame_no: int, bits: int) -> bytes:
        frame = self.camera.read(int(frame_no), 1)[0]
        if bits == 8:
            return (frame >> 4).astype(np.uint8).tobytes()
        if bits != 16:
            raise PdcError(ERROR_ILLEGAL_VALUE)
        return frame.astype("<u2").tobytes()

    def _transfer_done_at(self, nbytes: int) -> float:
        start = max(time.monotonic(), self._link_free_at)
        self._link_free_at = start + self.timing.frame_s(nbytes)
        return self._link_free_at

    def _pdc_GetMemImageData(self, dev: int, child: int, frame_no: int, bits: int, pointer: Any) -> None:
        data = self._frame_bytes(frame_no, bits)
        _sleep_until(self._transfer_done_at(len(data)))
        ctypes.memmove(_address(pointer), data, len(data))

    def _pdc_GetMemImageDataStart(self, dev: int, child: int, frame_no: int, bits: int, pointer: Any) -> None:
        if self._pending is not None:
            raise PdcError(ERROR_NO_TRANSFER)
        data = self._frame_bytes(frame_no, bits)
        self._pending = (int(bits), _address(pointer), self._transfer_done_at(len(data)), data)

    def _pdc_GetMemImageDataEnd(self, dev: int, child: int, bits: int, pointer: Any) -> None:
        if self._pending is None:
            raise PdcError(ERROR_NO_TRANSFER)
        start_bits, address, ready_at, data = self._pending
        self._pending = None
        if (int(bits), _address(pointer)) != (start_bits, address):
            raise PdcError(ERROR_ILLEGAL_VALUE)
        _sleep_until(ready_at)
        ctypes.memmove(address, data, len(data))


def _address(pointer: Any) -> int:
    return int(pointer.value if hasattr(pointer, "value") else pointer)


def _sleep_until(deadline: float) -> None:
    remaining = deadline - time.monotonic()
    if remaining > 0:
        time.sleep(remaining)
