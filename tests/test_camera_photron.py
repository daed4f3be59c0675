"""The Photron PDC backend against a mocked PDCLIB: exact call sequence, arguments and error handling."""

from __future__ import annotations

import ctypes
import dataclasses
import sys

import numpy as np
import pytest

from foundation.clock import ManualClock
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
from instruments.camera.photron import PhotronCamera, ip_host_order, load_pdc_library
from instruments.camera.settings import CameraSettings

ROWS, COLS = 4, 6


def _value(arg):
    """Plain value of an argument the driver passed (int, ctypes scalar, byref of a scalar)."""
    obj = getattr(arg, "_obj", arg)
    return getattr(obj, "value", obj)


class FakePdc:
    """A mocked PDCLIB whose functions answer like an SA1.1 (status machine, lists, memory)."""

    def __init__(self, mocker, *, recording_polls: int = 2, fail: dict[str, int] | None = None) -> None:
        self.lib = mocker.MagicMock(name="PDCLIB")
        self.status = pdc.STATUS_LIVE
        self.recording_polls = recording_polls
        self.fail = fail or {}
        self.triggered = False
        self.frames_read: list[int] = []
        self.memory_shape = (ROWS, COLS)
        self._transfer: tuple[int, int, int] | None = None  # frame, bits, buffer address in flight
        for name in dir(self):
            if name.startswith("PDC_"):
                getattr(self.lib, name).side_effect = self._wrap(name, getattr(self, name))

    def _wrap(self, name, handler):
        def call(*args):
            error = args[-1]._obj
            if name in self.fail:
                error.value = self.fail[name]
                return pdc.FAILED
            handler(*args[:-1])
            error.value = 1
            return pdc.SUCCEEDED

        return call

    @staticmethod
    def _fill_list(size_ref, array, values):
        size_ref._obj.value = len(values)
        for i, v in enumerate(values):
            array[i] = v

    def PDC_Init(self):
        pass

    def PDC_DetectDevice(self, interface, ip_list, count, param, info_ref):
        info = info_ref._obj
        info.m_nDeviceNum = 1
        info.m_DetectInfo[0].m_nDeviceCode = 0x07  # PDC_DEVTYPE_FCAM_SA1 (PDCDEV.h)
        info.m_DetectInfo[0].m_nTmpDeviceNo = ip_list[0]
        info.m_DetectInfo[0].m_nInterfaceCode = interface

    def PDC_OpenDevice(self, detect_ref, device_ref):
        device_ref._obj.value = 7

    def PDC_CloseDevice(self, dev):
        pass

    def PDC_GetStatus(self, dev, status_ref):
        if self.status in (pdc.STATUS_RECREADY, pdc.STATUS_ENDLESS) and self.triggered:
            self.status = pdc.STATUS_REC
        elif self.status == pdc.STATUS_REC:
            self.recording_polls -= 1
            if self.recording_polls <= 0:
                self.status = pdc.STATUS_LIVE
        status_ref._obj.value = self.status

    def PDC_SetStatus(self, dev, status):
        self.status = status

    def PDC_GetRecordRateList(self, dev, child, size, array):
        self._fill_list(size, array, [1000, 5000, 10000, 20000])

    def PDC_GetResolutionList(self, dev, child, size, array):
        self._fill_list(size, array, [(640 << 16) | 400, (COLS << 16) | ROWS])

    def PDC_GetShutterSpeedFpsList(self, dev, child, size, array):
        self._fill_list(size, array, [10000, 20000, 50000])

    def PDC_GetTriggerModeList(self, dev, size, array):
        self._fill_list(size, array, [pdc.TRIGGER_MODES[m] for m in ("start", "center", "end", "manual")])

    def PDC_GetExternalOutModeList(self, dev, port, size, array):
        self._fill_list(size, array, [0x01, 0x05, 0x0D])

    def PDC_IsFunction(self, dev, child, function, flag_ref):
        flag_ref._obj.value = bytes([1 if function == pdc.EXIST_BITDEPTH else 0])

    def PDC_GetMaxBitDepth(self, dev, child, depth_ref):
        ctypes.memmove(ctypes.addressof(depth_ref._obj), bytes([12]), 1)  # the SDK writes one char

    def PDC_SetRecordRate(self, dev, child, rate):
        pass

    def PDC_SetResolution(self, dev, child, width, height):
        pass

    def PDC_SetShutterSpeedFps(self, dev, child, fps):
        pass

    def PDC_SetExternalInMode(self, dev, port, mode):
        pass

    def PDC_SetExternalOutMode(self, dev, port, mode):
        pass

    def PDC_SetTriggerMode(self, dev, mode, aframes, rframes, rcount):
        pass

    def PDC_SetRecReady(self, dev):
        self.status = pdc.STATUS_RECREADY

    def PDC_SetEndless(self, dev):
        self.status = pdc.STATUS_ENDLESS

    def PDC_TriggerIn(self, dev):
        self.triggered = True

    def PDC_GetMemFrameInfo(self, dev, child, info_ref):
        info = info_ref._obj
        info.m_nStart, info.m_nEnd, info.m_nTrigger, info.m_nRecordedFrames = 0, 9, 0, 10

    def PDC_GetDeviceCode(self, dev, code_ref):
        code_ref._obj.value = 0x07

    def PDC_GetVersion(self, dev, child, version_ref):
        version_ref._obj.value = 210

    def PDC_GetMemResolution(self, dev, child, width_ref, height_ref):
        height_ref._obj.value, width_ref._obj.value = self.memory_shape

    def PDC_GetMemImageDataStart(self, dev, child, frame_no, bits, pointer):
        assert self._transfer is None, "a second transfer started before the first one ended"
        self._transfer = (frame_no, bits, pointer.value)

    def PDC_GetMemImageDataEnd(self, dev, child, bits, pointer):
        frame_no, start_bits, address = self._transfer
        assert (bits, pointer.value) == (start_bits, address), "End must name the Start's buffer"
        self._transfer = None
        frame = np.full(self.memory_shape, 100 + frame_no, dtype=np.uint16 if bits == 16 else np.uint8)
        ctypes.memmove(address, frame.ctypes.data, frame.nbytes)
        self.frames_read.append(frame_no)

    def calls(self):
        """(function name, plain arguments without the error pointer) in call order."""
        out = []
        for call in self.lib.mock_calls:
            name, args, _ = call
            if name.startswith("PDC_"):
                out.append((name, tuple(_value(a) for a in args[:-1])))
        return out


SETTINGS = CameraSettings(
    frame_rate_hz=10000,
    shutter_s=1 / 20000,
    cols=COLS,
    rows=ROWS,
    bit_depth=12,
    frame_count=5,
    trigger_mode="start",
    trigger_source="software",
)


def _camera(fake, **config):
    return PhotronCamera(fake.lib, CameraConfig(**config), clock=ManualClock())


def _triggered(fake, **config):
    """A camera connected, configured with SETTINGS, armed and triggered (the recording runs)."""
    camera = _camera(fake, **config)
    camera.connect()
    camera.configure(SETTINGS)
    camera.arm()
    camera.trigger()
    return camera


def test_full_recording_call_sequence(mocker):
    fake = FakePdc(mocker)
    camera = _triggered(fake, ip="192.168.0.10")
    info = camera.wait_recorded(timeout_s=1.0)
    chunks = []
    n = camera.download(chunks.append, chunk_frames=2)
    camera.close()

    assert info.recorded_frames == 10 and n == 5
    assert [c.shape for c in chunks] == [(2, ROWS, COLS), (2, ROWS, COLS), (1, ROWS, COLS)]
    frames = np.concatenate(chunks)
    assert frames.dtype == np.uint16
    assert frames[:, 0, 0].tolist() == [100, 101, 102, 103, 104]
    names = [name for name, _ in fake.calls()]
    # Status polls are interleaved wherever the driver waits; the order of the commands is what matters.
    commands = [n for n in names if n != "PDC_GetStatus"]
    assert commands == [
        "PDC_Init",
        "PDC_DetectDevice",
        "PDC_OpenDevice",
        "PDC_GetDeviceCode",
        "PDC_GetVersion",
        "PDC_SetStatus",
        "PDC_GetRecordRateList",
        "PDC_SetRecordRate",
        "PDC_GetRecordRateList",
        "PDC_GetResolutionList",
        "PDC_GetShutterSpeedFpsList",
        "PDC_GetTriggerModeList",
        "PDC_GetExternalOutModeList",
        "PDC_IsFunction",
        "PDC_GetMaxBitDepth",
        "PDC_SetResolution",
        "PDC_SetShutterSpeedFps",
        "PDC_SetExternalOutMode",
        "PDC_SetTriggerMode",
        "PDC_SetRecReady",
        "PDC_TriggerIn",
        "PDC_SetStatus",
        "PDC_GetMemFrameInfo",
        "PDC_GetMemResolution",
        "PDC_GetMemImageDataStart",
        *["PDC_GetMemImageDataEnd", "PDC_GetMemImageDataStart"] * 4,
        "PDC_GetMemImageDataEnd",
        "PDC_SetStatus",
        "PDC_CloseDevice",
    ]
    args = dict((name, a) for name, a in fake.calls() if name != "PDC_GetStatus")
    detect = next(a for name, a in fake.calls() if name == "PDC_DetectDevice")
    assert detect[0] == pdc.INTTYPE_G_ETHER and detect[1][0] == 0xC0A8000A and detect[2:4] == (1, 0)
    assert args["PDC_SetRecordRate"] == (7, 1, 10000)
    assert args["PDC_SetResolution"] == (7, 1, COLS, ROWS)
    assert args["PDC_SetShutterSpeedFps"] == (7, 1, 20000)
    assert args["PDC_SetExternalOutMode"] == (7, 1, pdc.EXT_OUT_EXPOSE_POSI)
    assert args["PDC_SetTriggerMode"] == (7, pdc.TRIGGER_MODES["start"], 0, 0, 0)
    reads = [a for name, a in fake.calls() if name == "PDC_GetMemImageDataStart"]
    assert [(a[0], a[1], a[2], a[3]) for a in reads] == [(7, 1, k, 16) for k in range(5)]
    assert fake.frames_read == [0, 1, 2, 3, 4]
    assert camera.identity() == {
        "ip": "192.168.0.10",
        "device_code": 0x07,
        "version": 210,
        "verified": {"bit_depth_from_camera": True},
        "settings": dataclasses.asdict(SETTINGS),
    }
    set_status = [a[1] for name, a in fake.calls() if name == "PDC_SetStatus"]
    assert set_status == [pdc.STATUS_LIVE, pdc.STATUS_PLAYBACK, pdc.STATUS_LIVE]


def test_trigger_mode_changed_only_in_live(mocker):
    fake = FakePdc(mocker)
    camera = _camera(fake)
    camera.connect()
    seen = []
    original = fake.lib.PDC_SetTriggerMode.side_effect
    fake.lib.PDC_SetTriggerMode.side_effect = lambda *a: (seen.append(fake.status), original(*a))[1]
    camera.configure(SETTINGS)
    assert seen == [pdc.STATUS_LIVE]


def test_stop_ends_a_recording_with_set_status_live(mocker):
    fake = FakePdc(mocker, recording_polls=1000)  # a long recording, still running when the stop comes
    camera = _camera(fake)
    camera.connect()
    camera.configure(SETTINGS)
    camera.arm()
    camera.trigger()
    camera.status()  # the trigger arrived: REC
    assert fake.status == pdc.STATUS_REC
    camera.stop()
    calls = [(n, a) for n, a in fake.calls() if n != "PDC_GetStatus"]
    assert calls[-3:] == [
        ("PDC_SetRecReady", (7,)),
        ("PDC_TriggerIn", (7,)),
        ("PDC_SetStatus", (7, pdc.STATUS_LIVE)),
    ]
    assert fake.status == pdc.STATUS_LIVE


def test_manual_mode_external_trigger_and_camera_master(mocker):
    fake = FakePdc(mocker)
    camera = _camera(fake, sync_master="camera", trigger_edge="falling", trigger_in_port=2, start_out_port=3)
    camera.connect()
    settings = CameraSettings(**{**SETTINGS.__dict__, "trigger_mode": "manual", "trigger_source": "external"})
    camera.configure(settings)
    camera.arm()
    calls = [(n, a) for n, a in fake.calls() if n != "PDC_GetStatus"]
    assert ("PDC_SetExternalInMode", (7, 2, pdc.EXT_IN_TRIGGER_NEGA)) in calls
    assert ("PDC_SetExternalOutMode", (7, 3, pdc.EXT_OUT_TRIGGER_POSI)) in calls
    assert ("PDC_SetTriggerMode", (7, pdc.TRIGGER_MODES["manual"], 5, 0, 0)) in calls
    names = [n for n, _ in calls]
    assert names[-2:] == ["PDC_SetRecReady", "PDC_SetEndless"]
    with pytest.raises(CameraStateError, match="TTL"):
        camera.trigger()


def test_every_failure_code_is_a_clear_error(mocker):
    fake = FakePdc(mocker, fail={"PDC_SetRecordRate": 110})
    camera = _camera(fake)
    camera.connect()
    with pytest.raises(
        PdcError, match=r"PDC_SetRecordRate failed: PDC error 110 \(only allowed in LIVE status\)"
    ):
        camera.configure(SETTINGS)
    fake = FakePdc(mocker, fail={"PDC_OpenDevice": 8})
    with pytest.raises(PdcError, match="device not found") as info:
        _camera(fake).connect()
    assert info.value.code == 8 and info.value.function == "PDC_OpenDevice"
    fake = FakePdc(mocker, fail={"PDC_GetStatus": 4242})
    camera = _camera(fake)
    camera.connect()
    with pytest.raises(PdcError, match="4242 \\(undocumented error code\\)"):
        camera.status()


def test_already_initialised_is_tolerated(mocker):
    fake = FakePdc(mocker, fail={"PDC_Init": 7})
    camera = _camera(fake)
    camera.connect()
    assert camera.device_no == 7


def test_settings_checked_against_camera_lists(mocker):
    fake = FakePdc(mocker)
    camera = _camera(fake)
    camera.connect()
    bad_rate = CameraSettings(**{**SETTINGS.__dict__, "frame_rate_hz": 3000})
    with pytest.raises(CameraSettingsError, match=r"frame_rate_hz = 3000 .*offers \[1000.0, 5000.0"):
        camera.configure(bad_rate)
    bad_res = CameraSettings(**{**SETTINGS.__dict__, "cols": 512, "rows": 512})
    with pytest.raises(CameraSettingsError, match=r"resolution = \(512, 512\)"):
        camera.configure(bad_res)
    bad_shutter = CameraSettings(**{**SETTINGS.__dict__, "shutter_s": 1 / 30000})
    with pytest.raises(CameraSettingsError, match="shutter_s"):
        camera.configure(bad_shutter)
    names = [n for n, _ in fake.calls()]
    assert "PDC_SetResolution" not in names and "PDC_SetTriggerMode" not in names


def test_no_trigger_times_out_with_status(mocker):
    fake = FakePdc(mocker)
    camera = _camera(fake)
    camera.connect()
    camera.configure(SETTINGS)
    camera.arm()
    with pytest.raises(CameraTimeoutError, match="status RECREADY \\(no trigger arrived\\)"):
        camera.wait_recorded(timeout_s=0.5)


def test_download_before_recording_is_refused(mocker):
    fake = FakePdc(mocker)
    camera = _camera(fake)
    camera.connect()
    camera.configure(SETTINGS)
    with pytest.raises(CameraStateError, match="nothing recorded"):
        camera.download(lambda frames: None)


def test_bit_depth_beyond_the_sensor_refused(mocker):
    fake = FakePdc(mocker)
    camera = _camera(fake)
    camera.connect()
    assert camera.max_bit_depth() == 12
    with pytest.raises(CameraSettingsError, match="bit_depth = 16 .*12 bits"):
        camera.configure(CameraSettings(**{**SETTINGS.__dict__, "bit_depth": 16}))


def test_ip_conversion_and_library_message():
    assert ip_host_order("192.168.0.10") == 0xC0A8000A
    if sys.platform != "win32":
        with pytest.raises(PdcUnavailableError, match="needs Windows with Photron's PDC SDK"):
            load_pdc_library("PDCLIB.dll")
    else:  # pragma: no cover - Windows without the SDK
        with pytest.raises(PdcUnavailableError, match="cannot load"):
            load_pdc_library("Z:/nowhere/PDCLIB.dll")


def test_is_function_error_21_means_not_supported(mocker):
    """The SA1.1 fails PDC_IsFunction with 21 for the bit-depth function: configure goes on, the bit
    depth comes from the config and the snapshot says so."""
    fake = FakePdc(mocker, fail={"PDC_IsFunction": pdc.ERROR_NOT_SUPPORTED})
    camera = _camera(fake, capabilities={"bit_depths": [8, 12]})
    camera.connect()
    camera.configure(SETTINGS)
    names = [n for n, _ in fake.calls()]
    assert "PDC_GetMaxBitDepth" not in names and "PDC_SetTriggerMode" in names
    assert camera.max_bit_depth() == 12
    assert camera.identity()["verified"] == {"bit_depth_from_camera": False}


def test_is_function_other_errors_still_fail(mocker):
    fake = FakePdc(mocker, fail={"PDC_IsFunction": 113})
    camera = _camera(fake)
    camera.connect()
    with pytest.raises(PdcError, match="PDC_IsFunction failed: PDC error 113"):
        camera.configure(SETTINGS)


def test_memory_resolution_differing_from_the_request_is_refused(mocker):
    fake = FakePdc(mocker)
    fake.memory_shape = (ROWS * 2, COLS)  # a larger frame than asked: a request-sized buffer would overflow
    camera = _triggered(fake)
    with pytest.raises(CameraError, match=f"holds {COLS}x{ROWS * 2} frames, not the {COLS}x{ROWS}"):
        camera.wait_recorded(timeout_s=1.0)
    with pytest.raises(CameraStateError, match="nothing recorded"):
        camera.download(lambda frames: None)


def test_a_failing_sink_leaves_no_transfer_outstanding(mocker):
    fake = FakePdc(mocker)
    camera = _triggered(fake)
    camera.wait_recorded(timeout_s=1.0)

    def sink(frames):
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        camera.download(sink, chunk_frames=2)
    names = [n for n, _ in fake.calls() if n.startswith("PDC_GetMemImageData")]
    assert names.count("PDC_GetMemImageDataStart") == names.count("PDC_GetMemImageDataEnd") == 3


def test_driver_against_the_simulated_pdclib():
    """The whole sequence against sim/pdc_library (written from the PDC headers, over the simulated
    camera): error 21 from PDC_IsFunction, memory resolution, pipelined frames bit-exact."""
    from foundation.clock import ScaledClock
    from sim.camera_server import SimCamera
    from sim.pdc_library import ReadoutTiming, SimPdcLibrary

    clock = ScaledClock(50.0)
    library = SimPdcLibrary(SimCamera(clock, seed=3), ReadoutTiming(latency_s=0.0, link_bytes_per_s=1e12))
    camera = PhotronCamera(library, CameraConfig(), clock=clock)
    camera.connect()
    settings = CameraSettings(
        frame_rate_hz=10000,
        shutter_s=1 / 20000,
        cols=256,
        rows=256,
        bit_depth=12,
        frame_count=7,
        trigger_mode="manual",
        trigger_source="software",
    )
    camera.configure(settings)
    camera.arm()
    camera.trigger()
    camera.wait_recorded(timeout_s=5.0)
    chunks = []
    assert camera.download(chunks.append, chunk_frames=3) == 7
    frames = np.concatenate(chunks)
    assert [c.shape[0] for c in chunks] == [3, 3, 1]
    np.testing.assert_array_equal(frames, np.stack([library.camera.read(k, 1)[0] for k in range(7)]))
    assert camera.identity()["verified"] == {"bit_depth_from_camera": False}
    camera.close()
