"""A simulated high-speed camera served over ``foundation.simlink`` (what the Photron PDC SDK is to the rig).

The logic object :class:`SimCamera` holds the camera's state machine and recording; :func:`serve_camera`
exposes it as ``camera.*`` methods on a :class:`~foundation.simlink.SimLinkServer`. It answers like the real
camera where it matters to a driver: settings must come from its own lists, the trigger mode changes
only in LIVE, a recording runs for ``frame_count / frame_rate_hz`` of simulated time after the trigger,
and frames are read out afterwards.

What it renders comes from a pluggable **frame source**: a callable ``frames(times_s) -> uint16 array
(n, rows, cols)`` given the centre time of each exposure (the intensifier gate centre) on the
simulated clock. The default renders dark frames (offset + read noise); the flame renderer plugs in
here. Recording at the simulated trigger time means a phase-locked source shows the flame at the right
phase of the forcing.

Dropped frames can be injected (``drop_slots``): the camera then misses those exposure slots: no
exposure pulse, no stored frame, and the recording runs on until ``frame_count`` frames are stored.
The exposure pulse times (``camera.exposures``) are what the simulated DAQ records on its exposure
channel, so frame-time reconstruction can find the gaps.

Simlink methods (params -> result; binary payloads little-endian):

===========================  ==============================================================
``camera.lists``             -> {frame_rates_hz, resolutions [[cols, rows]], shutter_fps, trigger_modes,
                                max_bit_depth, max_frames}
``camera.status``            -> {"status": "LIVE"|"RECREADY"|"REC"|"PLAYBACK"}
``camera.set_status``        {"status": "LIVE"|"PLAYBACK"}
``camera.configure``         {frame_rate_hz, shutter_s, cols, rows, bit_depth, frame_count, trigger_mode}
``camera.arm``               -> RECREADY
``camera.trigger``           {"time_s": t (optional; default now)}: software or TTL trigger
``camera.frame_info``        -> {start, end, trigger, recorded}
``camera.read``              {first, count} -> payload uint16 (count, rows, cols)
``camera.exposures``         -> {"gate_s": shutter}, payload float64 exposure start times
``camera.drop_slots``        {"slots": [k, ...]}: exposure slots the camera will miss
``camera.stop``              end a recording now (back to LIVE; frames exposed so far stay in memory)
===========================  ==============================================================
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from foundation.clock import Clock
from foundation.simlink import SimLinkServer

log = logging.getLogger(__name__)

FrameSource = Callable[[np.ndarray], np.ndarray]
"""``frames(times_s (n,)) -> uint16 (n, rows, cols)``: what the camera sees at each exposure centre."""


@dataclass(frozen=True)
class SimCameraLists:
    """What the simulated camera offers (an SA1.1-like subset)."""

    frame_rates_hz: tuple[float, ...] = (
        50,
        60,
        100,
        125,
        250,
        500,
        1000,
        2000,
        3000,
        5000,
        5400,
        10000,
        20000,
    )
    resolutions: tuple[tuple[int, int], ...] = ((1024, 1024), (640, 656), (640, 400), (512, 512), (256, 256))
    shutter_fps: tuple[float, ...] = (
        50,
        60,
        100,
        125,
        250,
        500,
        1000,
        2000,
        3000,
        5000,
        5400,
        10000,
        20000,
        50000,
        100000,
        1000000,
    )
    trigger_modes: tuple[str, ...] = ("start", "manual")
    max_bit_depth: int = 12
    max_frames: int = 21000


class DarkFrames:
    """Default frame source: a dark offset with Gaussian read noise (deterministic per seed)."""

    def __init__(
        self, shape: tuple[int, int], offset_counts: float = 40.0, noise_counts: float = 3.0, seed: int = 0
    ):
        self.shape = shape
        self.offset_counts = offset_counts
        self.noise_counts = noise_counts
        self._rng = np.random.default_rng(seed)

    def __call__(self, times_s: np.ndarray) -> np.ndarray:
        n = len(times_s)
        noise = self._rng.normal(self.offset_counts, self.noise_counts, size=(n, *self.shape))
        return np.clip(np.rint(noise), 0, 4095).astype(np.uint16)


@dataclass
class _Recording:
    settings: dict[str, Any]
    trigger_time_s: float
    slots: np.ndarray
    """Exposure slot index of each stored frame."""
    exposure_start_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    captured: Callable[[int, int], np.ndarray] | None = None
    """``render(first, count)`` of frames whose scene was taken when they were exposed (see ``capture``)."""


class SimCamera:
    """The simulated camera's state and physics (time, exposures, memory)."""

    def __init__(
        self,
        clock: Clock,
        frame_source: FrameSource | None = None,
        *,
        lists: SimCameraLists | None = None,
        trigger_delay_s: float = 0.0,
        seed: int = 0,
        on_trigger: Callable[[float], object] | None = None,
        capture: Callable[[np.ndarray], Callable[[int, int], np.ndarray] | None] | None = None,
    ) -> None:
        self._clock = clock
        self._source = frame_source
        self._capture = capture
        """Optional: called at the trigger with the frames' exposure centre times; returns the recording's
        ``render(first, count)`` (the scene as it is when exposed), or None to render at readout."""
        self.on_trigger = on_trigger
        """Called with the time of every trigger edge the camera receives: what its trigger output
        (``camera.start_out_port``) drives, the DAQ's start trigger when ``sync_master = "camera"``."""
        self.lists = lists or SimCameraLists()
        self.trigger_delay_s = trigger_delay_s
        """Time from the trigger edge to the start of the first exposure (camera latency)."""
        self._seed = seed
        self._lock = threading.Lock()
        self._status = "LIVE"
        self._settings: dict[str, Any] | None = None
        self._recording: _Recording | None = None
        self._drop_slots: set[int] = set()

    # -- state -----------------------------------------------------------------------------------
    def status(self) -> str:
        with self._lock:
            if self._status == "REC" and self._recording is not None:
                if self._clock.now() >= self._end_time_s(self._recording):
                    self._status = "LIVE"  # memory full: back to LIVE with the data kept
            return self._status

    def _end_time_s(self, rec: _Recording) -> float:
        rate = rec.settings["frame_rate_hz"]
        return rec.trigger_time_s + self.trigger_delay_s + (int(rec.slots[-1]) + 1) / rate

    def set_status(self, status: str) -> None:
        current = self.status()
        with self._lock:
            if status == "PLAYBACK":
                if self._recording is None:
                    raise RuntimeError("PDC error 12: no recorded data in camera memory")
                if current in ("RECREADY", "REC"):
                    raise RuntimeError(f"PDC error 14: camera mode error (status {current})")
            elif status != "LIVE":
                raise RuntimeError(f"PDC error 5: illegal status {status!r}")
            elif current in ("RECREADY", "REC"):
                self._end_recording()
            self._status = status

    def stop(self) -> None:
        """``PDC_SetStatus(LIVE)`` during a recording: it ends now (see :meth:`_end_recording`)."""
        self.set_status("LIVE")

    def _end_recording(self) -> None:
        """Keep only the frames whose exposure has ended by now; an armed camera forgets its arming."""
        rec = self._recording
        if rec is None:
            return
        if self._status == "RECREADY":
            self._recording = None
            return
        done = rec.exposure_start_s + float(rec.settings["shutter_s"]) <= self._clock.now()
        if not done.any():
            self._recording = None
            return
        rec.slots = rec.slots[done]
        rec.exposure_start_s = rec.exposure_start_s[done]
        log.info("sim camera stopped: %d frames kept", len(rec.slots))

    def configure(self, settings: dict[str, Any]) -> None:
        lists = self.lists
        if self.status() != "LIVE":
            raise RuntimeError("PDC error 110: settings change only in LIVE status")
        rate = float(settings["frame_rate_hz"])
        if rate not in lists.frame_rates_hz:
            raise RuntimeError(f"PDC error 5: record rate {rate:g} not in the list")
        if (int(settings["cols"]), int(settings["rows"])) not in lists.resolutions:
            raise RuntimeError(
                f"PDC error 5: resolution {settings['cols']}x{settings['rows']} not in the list"
            )
        fps = 1.0 / float(settings["shutter_s"])
        if not any(abs(fps - f) <= 1e-6 * f for f in lists.shutter_fps) or fps < rate:
            raise RuntimeError(f"PDC error 5: shutter 1/{fps:g} s not in the list at {rate:g} fps")
        if settings.get("trigger_mode", "start") not in lists.trigger_modes:
            raise RuntimeError(f"PDC error 21: trigger mode {settings.get('trigger_mode')!r} not supported")
        if not 1 <= int(settings["frame_count"]) <= lists.max_frames:
            raise RuntimeError(
                f"PDC error 5: frame count {settings['frame_count']} outside 1..{lists.max_frames}"
            )
        if int(settings["bit_depth"]) not in (8, 12, 16):
            raise RuntimeError(f"PDC error 5: bit depth {settings['bit_depth']}")
        with self._lock:
            self._settings = dict(settings)
            self._recording = None

    def arm(self) -> None:
        if self._settings is None:
            raise RuntimeError("PDC error 14: camera not configured")
        if self.status() != "LIVE":
            raise RuntimeError(f"PDC error 14: cannot arm in status {self._status}")
        with self._lock:
            self._recording = None
            self._status = "RECREADY"

    def drop_slots(self, slots: Sequence[int]) -> None:
        """Make the next recordings miss these exposure slots (0 = first exposure after the trigger)."""
        with self._lock:
            self._drop_slots = {int(s) for s in slots}

    def trigger(self, time_s: float | None = None) -> None:
        """The trigger edge (software or TTL) at ``time_s`` on the simulated clock (default: now)."""
        t0 = self._clock.now() if time_s is None else float(time_s)
        if self.on_trigger is not None:
            self.on_trigger(t0)
        with self._lock:
            if self._status != "RECREADY" or self._settings is None:
                return  # like the real camera: a trigger outside RECREADY is ignored
            n = int(self._settings["frame_count"])
            slots = [k for k in range(n + len(self._drop_slots)) if k not in self._drop_slots][:n]
            rate = float(self._settings["frame_rate_hz"])
            rec = _Recording(self._settings, t0, np.asarray(slots, dtype=np.int64))
            rec.exposure_start_s = t0 + self.trigger_delay_s + rec.slots / rate
            if self._capture is not None:
                rec.captured = self._capture(rec.exposure_start_s + float(self._settings["shutter_s"]) / 2)
            self._recording = rec
            self._status = "REC"
            log.debug("sim camera triggered at %.6f s: %d frames", t0, n)

    # -- memory ----------------------------------------------------------------------------------
    def _require_playback(self) -> _Recording:
        if self.status() != "PLAYBACK" or self._recording is None:
            raise RuntimeError(f"PDC error 111: only in PLAYBACK with data (status {self._status})")
        return self._recording

    @property
    def settings(self) -> dict[str, Any] | None:
        """The configured recording settings (a copy; ``None`` before :meth:`configure`)."""
        settings = self._settings
        return None if settings is None else dict(settings)

    @property
    def frame_shape(self) -> tuple[int, int] | None:
        """``(rows, cols)`` of the configured recording (``None`` before :meth:`configure`)."""
        settings = self._settings
        return None if settings is None else (int(settings["rows"]), int(settings["cols"]))

    def frame_info(self) -> dict[str, int]:
        rec = self._require_playback()
        n = len(rec.slots)
        return {"start": 0, "end": n - 1, "trigger": 0, "recorded": n}

    def frame_centre_times_s(self) -> np.ndarray:
        """Centre of each stored frame's exposure (the intensifier gate), simulated clock, s."""
        rec = self._recording
        if rec is None:
            return np.zeros(0)
        return rec.exposure_start_s + float(rec.settings["shutter_s"]) / 2

    def exposures(self) -> tuple[np.ndarray, float]:
        """Start times of every exposure that happened so far, and the gate length (s)."""
        if self._recording is None:
            return np.zeros(0), 0.0
        rec = self._recording
        done = rec.exposure_start_s <= self._clock.now()
        return rec.exposure_start_s[done], float(rec.settings["shutter_s"])

    def read(self, first: int, count: int) -> np.ndarray:
        rec = self._require_playback()
        n = len(rec.slots)
        if first < 0 or count < 0 or first + count > n:
            raise RuntimeError(f"PDC error 13: frames {first}..{first + count - 1} outside 0..{n - 1}")
        times = self.frame_centre_times_s()[first : first + count]
        shape = (int(rec.settings["rows"]), int(rec.settings["cols"]))
        if rec.captured is not None:
            frames = np.asarray(rec.captured(first, count))
        else:
            source = self._source or DarkFrames(shape, seed=self._seed + first)
            frames = np.asarray(source(times))
        if frames.shape != (count, *shape):
            raise RuntimeError(f"frame source returned {frames.shape}, camera is set to {(count, *shape)}")
        limit = 2 ** int(rec.settings["bit_depth"]) - 1
        if frames.dtype == np.uint16 and int(frames.max(initial=0)) <= limit:
            return frames
        return np.clip(frames, 0, limit).astype(np.uint16)  # the ADC saturates


def serve_camera(server: SimLinkServer, camera: SimCamera) -> None:
    """Register the ``camera.*`` methods of ``camera`` on ``server``."""

    def lists(params: dict, payload: bytes) -> tuple[Any, bytes]:
        ls = camera.lists
        return (
            {
                "frame_rates_hz": list(ls.frame_rates_hz),
                "resolutions": [list(r) for r in ls.resolutions],
                "shutter_fps": list(ls.shutter_fps),
                "trigger_modes": list(ls.trigger_modes),
                "max_bit_depth": ls.max_bit_depth,
                "max_frames": ls.max_frames,
            },
            b"",
        )

    def read(params: dict, payload: bytes) -> tuple[Any, bytes]:
        frames = camera.read(int(params["first"]), int(params["count"]))
        data = memoryview(np.ascontiguousarray(frames, dtype="<u2")).cast("B")  # no extra copy
        return {"shape": list(frames.shape)}, data

    def exposures(params: dict, payload: bytes) -> tuple[Any, bytes]:
        starts, gate_s = camera.exposures()
        return {"gate_s": gate_s, "count": len(starts)}, starts.astype("<f8").tobytes()

    methods = {
        "camera.lists": lists,
        "camera.status": lambda p, b: ({"status": camera.status()}, b""),
        "camera.set_status": lambda p, b: (camera.set_status(str(p["status"])), b""),
        "camera.configure": lambda p, b: (camera.configure(p), b""),
        "camera.arm": lambda p, b: (camera.arm(), b""),
        "camera.trigger": lambda p, b: (camera.trigger(p.get("time_s")), b""),
        "camera.frame_info": lambda p, b: (camera.frame_info(), b""),
        "camera.read": read,
        "camera.exposures": exposures,
        "camera.drop_slots": lambda p, b: (camera.drop_slots(p.get("slots", [])), b""),
        "camera.stop": lambda p, b: (camera.stop(), b""),
    }
    for name, handler in methods.items():
        server.register(name, handler)


def start_sim_camera(
    clock: Clock,
    frame_source: FrameSource | None = None,
    *,
    server: SimLinkServer | None = None,
    **options: Any,
) -> tuple[SimLinkServer, SimCamera, str]:
    """Start (or reuse) a loopback simlink server with a simulated camera on it.

    Returns the server, the camera logic object (for the simulated DAQ to trigger it and read its
    exposure pulses) and the endpoint ``tcp://127.0.0.1:PORT`` to give to ``camera.endpoint``.
    """
    camera = SimCamera(clock, frame_source, **options)
    if server is None:
        server = SimLinkServer().start()
    serve_camera(server, camera)
    host, port = server.address
    return server, camera, f"tcp://{host}:{port}"
