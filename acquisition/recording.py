"""Recording one run: frames streamed from the camera, pressure and exposure pulses from the DAQ, into
one run file, with the MFC readings and the forcing setting logged alongside.

Synchronised runs (unforced, forced) follow the sync plan (``instruments/camera/sync.py``): camera and
DAQ start on one TTL edge, and the DAQ records the camera's exposure pulses on ``daq.exposure_channel``
next to the pressures. The sensors' volts stream into ``/daq/pressure_v`` (samples, sensors) block by
block (each block's amplitude goes to the pressure interlock); when the record is complete the whole of
it is converted through the Kulite chain (:class:`instruments.kulite.KuliteChain`, gain and phase
corrections) into ``/daq/pressure_pa``, as :class:`acquisition.pressure_recorder.DaqPressureRecorder`
converts a tuning's records. Runs without pressure (calibration, dark, background, flat) trigger the
camera in software; a flat run is one recording per light level (:func:`record_flat_run`).

After the download the frames are checked: the camera must deliver the requested count (else the run
fails), and the exposure pulses are matched to the frames (``analysis.frame_times``); dropped or
extra frames are written to ``/camera/timing`` and ``/camera`` attributes and logged as a warning
event (the run stays complete: the frames it holds are good and their times are known).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numpy as np
from tqdm import tqdm

from acquisition.forcing_setting import ForcingSetting
from acquisition.mfc_log import MfcLog
from acquisition.procedures import extinguish, guard_hot_time
from acquisition.run_validity import SIGNAL_DATASET
from acquisition.session import Session
from acquisition.validity import flame_signal_counts
from analysis.frame_times import describe, frame_timing, write_frame_timing
from foundation.config import RigConfig
from foundation.errors import CtcError
from foundation.runfile import RunWriter
from instruments.camera.settings import CameraSettings, DeviceLists, check_device_lists
from instruments.camera.sync import camera_run_attrs, sync_plan
from instruments.kulite import KuliteChain
from instruments.mfc import MFCReading
from instruments.protocols import Camera

log = logging.getLogger(__name__)

DAQ_MARGIN_S = 0.05
"""Pressure recorded beyond the last frame, s."""
DAQ_BLOCK_S = 0.1
COUNTER = "ctr0"
TRIGGER_PULSE_S = 1e-3
CHUNK_BYTES = 4 * 2**20
"""Largest download chunk: frames are streamed, never held in memory beyond this."""


class RecordingError(CtcError):
    """The camera or DAQ did not deliver the run as requested."""


@dataclass(frozen=True)
class RunRequest:
    """What one run records."""

    kind: str
    frames: int
    frame_rate_hz: float
    resolution: tuple[int, int]
    """(cols, rows)."""
    bit_depth: int
    shutter_s: float | None = None
    pressure_sample_rate_hz: float | None = None
    """None: no DAQ (software-triggered camera)."""
    pressure_channels: tuple[str, ...] = ()


def choose_shutter_s(request: RunRequest, lists: DeviceLists) -> float:
    """The plan's shutter, or the longest listed exposure at most half a frame period.

    Half a period leaves the exposure pulse a low phase between frames, so the DAQ sees every edge.
    """
    if request.shutter_s is not None:
        return request.shutter_s
    candidates = [f for f in lists.shutter_fps if f >= 2 * request.frame_rate_hz]
    if not candidates:
        raise RecordingError(
            f"{request.kind}: no camera shutter of at most half the frame period at {request.frame_rate_hz:g} Hz; "
            "set camera.shutter_s in the plan"
        )
    return 1.0 / min(candidates)


def camera_settings(rig: RigConfig, request: RunRequest, lists: DeviceLists) -> CameraSettings:
    """The camera settings of ``request``, checked against what the connected camera lists."""
    cols, rows = request.resolution
    synced = request.pressure_sample_rate_hz is not None
    settings = CameraSettings(
        frame_rate_hz=request.frame_rate_hz,
        shutter_s=choose_shutter_s(request, lists),
        cols=cols,
        rows=rows,
        bit_depth=request.bit_depth,
        frame_count=request.frames,
        trigger_source=sync_plan(rig).camera_trigger_source if synced else "software",
    )
    check_device_lists(settings, lists)
    return settings


def record_forcing(writer: RunWriter, setting: ForcingSetting | None, source: str = "") -> None:
    """The forcing setting of the run in ``/forcing`` (attributes and a per-channel table); ``source``
    says where it came from (a saved file, the hot tuning)."""
    if setting is None:
        writer.set_attrs("forcing", enabled=False)
        return
    channels = sorted(setting.channels, key=lambda ch: ch.channel)
    writer.set_attrs(
        "forcing",
        enabled=True,
        freq_hz=setting.freq_hz,
        target_sr=setting.target_sr,
        target_amplitude_pa=setting.target_amplitude_pa,
        spin_ratio=setting.spin_ratio,
        amplitude_pa=setting.amplitude_pa,
        converged=setting.converged,
        condition=setting.condition,
        tuned_utc=setting.tuned_utc,
        source=source,
    )
    writer.write_dataset("forcing/channel", np.asarray([ch.channel for ch in channels], dtype=np.int64), "1")
    writer.write_dataset("forcing/amplitude_vpp", np.asarray([ch.amplitude_vpp for ch in channels]), "V")
    writer.write_dataset("forcing/phase_deg", np.asarray([ch.phase_deg for ch in channels]), "deg")


def _poll_mfcs(s: Session, mfc_log: MfcLog) -> None:
    readings: dict[str, MFCReading | None] = {}
    for name, mfc in s.devices.mfcs.items():
        try:
            readings[name] = mfc.read()
        except Exception as exc:  # the run log records the gap; the interlocks judge communication
            log.warning("mfc.%s poll for the run log failed: %s", name, exc)
            readings[name] = None
    mfc_log.add(s.clock.now(), readings)


def record_run(
    s: Session,
    writer: RunWriter,
    request: RunRequest,
    mfc_log: MfcLog,
    *,
    flame_out_to_download: bool = False,
) -> None:
    """Record ``request`` into ``writer`` (an open run file); the caller completes or aborts it.

    ``flame_out_to_download``: put the flame out once the frames are exposed, before they download (the
    last hot run of a sitting: the frames are safe in camera memory, and a long download then cannot run
    into the hot-run limit)."""
    camera = s.devices.camera
    if camera is None:
        raise RecordingError(f"{request.kind}: the rig has no camera")
    rig = s.rig
    synced = request.pressure_sample_rate_hz is not None
    if synced and s.devices.daq is None:
        raise RecordingError(f"{request.kind}: pressure requested but the rig has no DAQ")
    settings = camera_settings(rig, request, camera.device_lists())
    cols, rows = request.resolution
    s.step(f"{request.kind}: configure the camera")
    camera.configure(settings)
    _create_frames(writer, rows, cols, request.bit_depth)
    writer.set_attrs("camera", **camera_run_attrs(settings, rig), requested_frames=request.frames)
    _poll_mfcs(s, mfc_log)
    writer.set_attrs("camera", recording_from_clock_s=s.clock.now())
    if synced:
        _record_synced(s, writer, request, camera, settings, mfc_log)
    else:
        s.step(f"{request.kind}: record")
        camera.arm()
        camera.trigger()
    _download_recorded(s, writer, camera, settings, request.kind, flame_out=flame_out_to_download)
    _poll_mfcs(s, mfc_log)
    mfc_log.drain_into(writer)
    _check_frames(writer, request, synced)


def record_flat_run(s: Session, writer: RunWriter, levels: list[RunRequest], mfc_log: MfcLog) -> None:
    """A flat-field run: one software-triggered recording per light level (``levels``: one request per
    gate width), appended into one run file, with the level of every frame in ``/camera/flat_level``
    (the intensifier gate width, ``units = "s"``) as ``reconstruction.preprocess`` reads it."""
    camera = s.devices.camera
    if camera is None:
        raise RecordingError("flat: the rig has no camera")
    rig, lists = s.rig, camera.device_lists()
    first = levels[0]
    cols, rows = first.resolution
    _create_frames(writer, rows, cols, first.bit_depth)
    _poll_mfcs(s, mfc_log)
    per_frame: list[float] = []
    gates: list[float] = []
    for k, request in enumerate(levels):
        settings = camera_settings(rig, request, lists)
        attrs = camera_run_attrs(settings, rig)
        gate_s = float(attrs["intensifier_gate_width_s"])
        s.step(f"flat: level {k + 1} of {len(levels)}, gate {gate_s * 1e6:g} us: configure and record")
        camera.configure(settings)
        camera.arm()
        camera.trigger()
        _download_recorded(s, writer, camera, settings, "flat")
        per_frame += [gate_s] * request.frames
        gates.append(gate_s)
    total = sum(r.frames for r in levels)
    writer.set_attrs("camera", **attrs, requested_frames=total, flat_gate_widths_s=gates,
                     frames_per_level=first.frames)  # fmt: skip
    writer.write_dataset("camera/flat_level", np.asarray(per_frame), "s",
                         description="intensifier gate width of each frame: the relative light level")  # fmt: skip
    _poll_mfcs(s, mfc_log)
    mfc_log.drain_into(writer)
    _check_frames(writer, replace(first, frames=total), synced=False)


def _create_frames(writer: RunWriter, rows: int, cols: int, bit_depth: int) -> None:
    """``/camera/frames`` and the per-frame signal the validity gate judges (``acquisition.validity``)."""
    writer.create_frames(rows, cols, bit_depth)
    writer.create_growing(SIGNAL_DATASET, (), np.float64, "counts", chunk_rows=4096,
                          description="each frame's 99th-percentile level above its median (flame signal)")  # fmt: skip


def _download_recorded(s: Session, writer: RunWriter, camera: Camera, settings: CameraSettings, kind: str,
                       flame_out: bool = False) -> None:  # fmt: skip
    s.step(f"{kind}: download frames")
    camera.wait_recorded(timeout_s=settings.duration_s + 10.0)
    writer.set_attrs("camera", recorded_until_clock_s=s.clock.now())
    if flame_out and s.monitor.flame_lit:
        extinguish(s)
    _download(s, writer, camera, settings, s.rig.camera.readout_chunk_frames)


def _record_synced(
    s: Session,
    writer: RunWriter,
    request: RunRequest,
    camera: Camera,
    settings: CameraSettings,
    mfc_log: MfcLog,
) -> None:
    rig, daq = s.rig, s.devices.daq
    assert daq is not None
    chain = KuliteChain(
        [next(x for x in rig.sensors if x.name == name) for name in request.pressure_channels]
    )
    channels = [*chain.channels, rig.daq.exposure_channel]
    rate = float(request.pressure_sample_rate_hz or rig.daq.sample_rate_hz)
    total = math.ceil((settings.duration_s + DAQ_MARGIN_S) * rate)
    timing = daq.configure(
        channels,
        rate,
        samples_per_channel=total,
        start_trigger=rig.daq.start_trigger,
        range_v=rig.daq.range_v,
    )
    total = math.ceil((settings.duration_s + DAQ_MARGIN_S) * timing.sample_rate_hz)
    writer.set_attrs(
        "daq",
        **timing.as_attrs(),
        sensor_names=list(chain.names),
        sensor_angles_deg=chain.azimuths_deg,
        requested_samples=total,
        gain_correction=[x.gain_correction for x in chain.sensors],
        phase_correction_deg=[x.phase_correction_deg for x in chain.sensors],
    )
    block = max(2, int(DAQ_BLOCK_S * timing.sample_rate_hz))
    writer.create_growing("daq/pressure_v", (len(chain.sensors),), np.float64, "V", chunk_rows=block)
    writer.create_growing("daq/exposure_v", (), np.float64, "V", chunk_rows=block)
    s.step(f"{request.kind}: record")
    if sync_plan(rig).master == "daq":
        camera.arm()
        daq.start()
        daq.pulse(COUNTER, high_time_s=TRIGGER_PULSE_S, terminal=rig.daq.start_trigger)
    else:
        daq.start()
        camera.arm()
        camera.trigger()
    done = 0
    with tqdm(
        total=total,
        desc=f"{request.kind} recording",
        unit="sample",
        unit_scale=True,
        disable=None if s.progress else True,
    ) as bar:
        try:
            while done < total:
                s.checkpoint()
                n = min(block, total - done)
                volts = daq.read(n, timeout_s=10.0 + n / timing.sample_rate_hz)
                writer.append("daq/pressure_v", volts[:-1].T)
                writer.append("daq/exposure_v", volts[-1])
                s.monitor.report_pressure(chain.pressures_pa(volts, channels), timing.sample_rate_hz)
                mfc_log.drain_into(writer)
                done += n
                bar.update(n)
        finally:
            daq.stop()
    if daq.simulated_trigger_time_s is not None:  # ties the record to the simulator's clock (its truth)
        writer.set_attrs("daq", simulated_trigger_time_s=daq.simulated_trigger_time_s)
    s.checkpoint()
    # the whole record through the chain at once: the phase corrections need whole records
    with writer.locked() as f:
        volts = f["daq/pressure_v"][...].T
    writer.write_dataset(
        "daq/pressure_pa", chain.pressures_pa(volts, chain.channels), "Pa", sensor_names=list(chain.names)
    )


def _download(s: Session, writer: RunWriter, camera: Camera, settings: CameraSettings, chunk: int) -> None:
    chunk = max(1, min(chunk, CHUNK_BYTES // (2 * settings.rows * settings.cols)))
    with tqdm(
        total=settings.frame_count, desc="download", unit="frame", disable=None if s.progress else True
    ) as bar:
        done = [0]  # frames downloaded so far

        def sink(frames: np.ndarray) -> None:
            s.checkpoint()
            guard_hot_time(s)
            writer.append_frames(frames)
            writer.append(SIGNAL_DATASET, flame_signal_counts(frames))
            bar.update(len(frames))
            done[0] += len(frames)
            if s.feed is not None and len(frames):  # the camera's last frame, for the live view
                s.feed.set("frame", {"image": np.array(frames[-1]), "run": writer.kind,
                                     "done": done[0], "total": settings.frame_count})  # fmt: skip

        camera.download(sink, chunk_frames=chunk)


def _check_frames(writer: RunWriter, request: RunRequest, synced: bool) -> None:
    with writer.locked() as f:
        got = int(f["camera/frames"].shape[0])
    writer.set_attrs("camera", recorded_frames=got)
    if got != request.frames:
        raise RecordingError(f"{request.kind}: the camera delivered {got} frames, {request.frames} requested")
    if not synced:
        return
    with writer.locked() as f:
        times, flags, report = frame_timing(f)
        write_frame_timing(f, times, flags, report)
    writer.append("camera/frame_time_s", times)
    writer.set_attrs(
        "camera",
        dropped_frames=len(report.dropped_slots),
        extra_pulses=report.extra_pulses,
        frames_without_pulse=report.unmatched_frames,
    )
    summary = describe(report)
    if report.ok:
        writer.log_event(f"frames checked against the exposure pulses: {summary}")
    else:
        writer.log_event(f"frame check: {summary}", level="warning")
        log.warning("%s: %s", request.kind, summary)
