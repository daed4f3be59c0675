"""Frame times on the DAQ clock, from the camera's exposure pulses recorded by the DAQ.

The camera's exposure output (high while the intensifier is gated) is recorded on the DAQ's exposure
channel (``/daq/exposure_v``). Each pulse's rising and falling edges are found by a threshold crossing
midway between the low and high levels, with linear interpolation between samples (sub-sample
precision); the frame time is the centre of the gate, the midpoint of the two edges. The DAQ's
delta-sigma filter delays its data by ``filter_delay_samples`` (``/daq`` attribute, tens of samples,
about 0.8 ms at 51.2 kS/s, i.e. hundreds of degrees at 955 Hz), so that delay is subtracted:
``t = (centre_sample - filter_delay_samples) / sample_rate_hz``. Times share the pressure's clock
(t = 0 at the DAQ's start trigger) and are therefore *exactly* what phase averaging needs, whatever the
camera's own clock does.

Dropped and extra frames. Pulse intervals are counted in units of the measured frame period: an interval
of k periods means k - 1 exposure slots the camera missed (those frames are flagged
:data:`FLAG_AFTER_GAP`); a pulse closer than half a period to the previous one is a glitch or an extra
exposure and is dropped (:data:`FLAG_EXTRA_PULSE`). More pulses than frames: the surplus at the end is
reported; fewer: the frames beyond the last pulse get extrapolated times (:data:`FLAG_NO_PULSE`).

Fallback when no pulses were recorded: ``t_i = trigger_time_s + i / frame_rate_hz + shutter_s / 2``
(:data:`FLAG_FALLBACK` on every frame). How far to trust it: the camera's and the DAQ's clocks
differ by some tens of ppm (crystal tolerance), and the error grows linearly with time,
``dt = ppm * 1e-6 * t``. At 50 ppm it is one DAQ sample (19.5 us at 51.2 kS/s) after 0.39 s, one
frame period at 10 kHz (100 us) after 2 s, i.e. the end of a 20000-frame forced run, where it is
34 degrees of a 955 Hz cycle: more than a 30-degree phase bin. Add to that the camera's unknown trigger
latency. So the fallback serves unforced runs and short recordings; forced runs need the pulses.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from foundation.errors import RunFileError
from foundation.run_reader import RunReader
from foundation.runfile import utc_now

log = logging.getLogger(__name__)

FLAG_FALLBACK = 1
"""Time from trigger + index / frame rate (no exposure pulses)."""
FLAG_AFTER_GAP = 2
"""The camera missed one or more exposure slots just before this frame (dropped frames)."""
FLAG_NO_PULSE = 4
"""No pulse recorded for this frame (beyond the last pulse): time extrapolated by the measured period."""
FLAG_EXTRA_PULSE = 8
"""A spurious pulse next to this frame was discarded."""
FLAG_NAMES = {FLAG_FALLBACK: "fallback", FLAG_AFTER_GAP: "after_gap", FLAG_NO_PULSE: "no_pulse",
              FLAG_EXTRA_PULSE: "extra_pulse"}  # fmt: skip

MIN_SWING_V = 1.0
"""Smallest high-low difference taken as a pulse train (a TTL swings about 3-5 V)."""


@dataclass(frozen=True)
class FrameTimingReport:
    """What the frame-time reconstruction found; written to ``/camera/timing`` attributes."""

    source: str
    """``exposure_pulses`` or ``fallback``."""
    n_frames: int
    n_pulses: int
    nominal_period_s: float
    period_s: float
    """Measured mean frame period on the DAQ clock (nominal for the fallback)."""
    clock_mismatch_ppm: float
    """Camera clock relative to the DAQ clock: (period_s / nominal_period_s - 1) * 1e6."""
    filter_delay_samples: float
    threshold_v: float = float("nan")
    dropped_slots: list[int] = field(default_factory=list)
    """Exposure slots (counted from the first pulse) where the camera took no exposure."""
    extra_pulses: int = 0
    unmatched_frames: int = 0
    first_frame_time_s: float = float("nan")

    @property
    def ok(self) -> bool:
        """Pulses found, one per frame, none dropped or extra."""
        return (
            self.source == "exposure_pulses"
            and not self.dropped_slots
            and self.extra_pulses == 0
            and self.unmatched_frames == 0
        )


def threshold_edges(signal: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Fractional sample indices of rising and falling crossings of ``threshold`` (linear interpolation)."""
    x = np.asarray(signal, dtype=np.float64)
    above = x > threshold
    change = np.flatnonzero(above[1:] != above[:-1])  # crossing between change and change + 1
    x0, x1 = x[change], x[change + 1]
    position = change + (threshold - x0) / (x1 - x0)
    rising = above[change + 1]
    return position[rising], position[~rising]


def gate_centres(signal: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (fractional sample index) of every complete pulse, and the threshold used.

    The threshold is midway between the low and high levels (1st and 99th percentiles). Returns an
    empty array when the signal does not swing by :data:`MIN_SWING_V`.
    """
    x = np.asarray(signal, dtype=np.float64)
    if x.size < 3:
        return np.zeros(0), float("nan")
    low, high = np.percentile(x, [1, 99])
    if high - low < MIN_SWING_V:
        return np.zeros(0), float("nan")
    threshold = 0.5 * (low + high)
    rising, falling = threshold_edges(x, threshold)
    # pair each rising edge with the first falling edge after it; drop incomplete pulses at the ends
    idx = np.searchsorted(falling, rising)
    complete = idx < falling.size
    rising, idx = rising[complete], idx[complete]
    if rising.size > 1:  # two rising edges before one falling edge cannot happen for a clean pulse
        keep = np.r_[idx[1:] != idx[:-1], True]
        rising, idx = rising[keep], idx[keep]
    return 0.5 * (rising + falling[idx]), threshold


def match_pulses(
    centres_s: np.ndarray, n_frames: int, nominal_period_s: float
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Assign pulse times to ``n_frames`` frames; returns (times_s, flags, findings)."""
    flags = np.zeros(n_frames, dtype=np.uint8)
    c = np.asarray(centres_s, dtype=np.float64)
    extra = 0
    # glitches / extra exposures: closer than half a nominal period to the previous kept pulse
    if c.size > 1:
        keep = np.ones(c.size, dtype=bool)
        last = c[0]
        for j in range(1, c.size):
            if c[j] - last < 0.5 * nominal_period_s:
                keep[j] = False
            else:
                last = c[j]
        extra_at = np.flatnonzero(~keep)
        extra = int(extra_at.size)
        extra_frames = np.cumsum(keep)[extra_at] - 1  # the kept pulse before each glitch
        c = c[keep]
    else:
        extra_frames = np.zeros(0, dtype=np.int64)
    if c.size > 1:
        diffs = np.diff(c)
        period = float(np.median(diffs))
        slots_per_gap = np.rint(diffs / period).astype(np.int64)
        period = float((c[-1] - c[0]) / np.sum(slots_per_gap))  # mean over the run: the clock ratio
        slots = np.r_[0, np.cumsum(slots_per_gap)]
    else:
        period, slots = nominal_period_s, np.zeros(c.size, dtype=np.int64)
    missing = np.setdiff1d(np.arange(slots[-1] + 1 if slots.size else 0), slots)
    n_match = min(n_frames, c.size)
    times = np.empty(n_frames)
    times[:n_match] = c[:n_match]
    if n_frames > c.size:
        last = c[-1] if c.size else 0.0
        times[c.size :] = last + period * np.arange(1, n_frames - c.size + 1)
        flags[c.size :] |= FLAG_NO_PULSE
    gaps_before = np.r_[False, np.diff(slots) > 1][:n_match]
    flags[:n_match][gaps_before] |= FLAG_AFTER_GAP
    flags[extra_frames[extra_frames < n_frames]] |= FLAG_EXTRA_PULSE
    findings = {
        "period_s": period,
        "dropped_slots": [int(s) for s in missing if s < (slots[n_match - 1] if n_match else 0)],
        "extra_pulses": extra + max(0, int(c.size) - n_frames),
        "unmatched_frames": max(0, n_frames - int(c.size)),
    }
    return times, flags, findings


@contextmanager
def _as_file(run: str | Path | h5py.File | h5py.Group) -> Iterator[h5py.File | h5py.Group]:
    if isinstance(run, (h5py.File, h5py.Group)):
        yield run
    else:
        with RunReader(run, allow_partial=True) as reader:
            yield reader.file


def frame_times(run: str | Path | h5py.File | h5py.Group) -> tuple[np.ndarray, np.ndarray]:
    """Times (s, DAQ clock) and flags (uint8 bits ``FLAG_*``) of every frame of ``run``.

    ``run`` is a run-file path or an open h5py file. Reads ``/camera/frames`` (frame count),
    ``/camera`` attributes ``frame_rate_hz`` (and ``trigger_time_s``, ``shutter_s`` for the fallback),
    ``/daq/exposure_v`` and ``/daq`` attributes ``sample_rate_hz``, ``filter_delay_samples``.
    """
    times, flags, _ = frame_timing(run)
    return times, flags


def frame_timing(
    run: str | Path | h5py.File | h5py.Group,
) -> tuple[np.ndarray, np.ndarray, FrameTimingReport]:
    """Like :func:`frame_times`, with the :class:`FrameTimingReport`."""
    with _as_file(run) as f:
        if "camera/frames" not in f:
            raise RunFileError(f"{_name(f)}: no /camera/frames: nothing to time")
        n_frames = int(f["camera/frames"].shape[0])
        cam = f["camera"].attrs
        if "frame_rate_hz" not in cam:
            raise RunFileError(f"{_name(f)}: /camera has no frame_rate_hz attribute")
        nominal = 1.0 / float(cam["frame_rate_hz"])
        daq = f["daq"].attrs if "daq" in f else {}
        delay = float(daq.get("filter_delay_samples", 0.0))
        centres = np.zeros(0)
        threshold = float("nan")
        if "daq/exposure_v" in f:
            if "sample_rate_hz" not in daq:
                raise RunFileError(f"{_name(f)}: /daq has no sample_rate_hz attribute")
            if "filter_delay_samples" not in daq:
                log.warning("%s: /daq has no filter_delay_samples; assuming 0", _name(f))
            rate = float(daq["sample_rate_hz"])
            samples, threshold = gate_centres(np.asarray(f["daq/exposure_v"][...]).reshape(-1))
            centres = (samples - delay) / rate
        if centres.size == 0:
            trigger = float(cam.get("trigger_time_s", 0.0))
            shutter = float(cam.get("shutter_s", 0.0))
            times = trigger + np.arange(n_frames) * nominal + shutter / 2
            flags = np.full(n_frames, FLAG_FALLBACK, dtype=np.uint8)
            log.warning("%s: no exposure pulses; frame times from trigger + index / rate", _name(f))
            first = float(times[0]) if n_frames else float("nan")
            report = FrameTimingReport(
                "fallback", n_frames, 0, nominal, nominal, 0.0, delay, threshold, first_frame_time_s=first
            )
            return times, flags, report
        times, flags, found = match_pulses(centres, n_frames, nominal)
        report = FrameTimingReport(
            source="exposure_pulses",
            n_frames=n_frames,
            n_pulses=int(centres.size),
            nominal_period_s=nominal,
            period_s=found["period_s"],
            clock_mismatch_ppm=(found["period_s"] / nominal - 1.0) * 1e6,
            filter_delay_samples=delay,
            threshold_v=threshold,
            dropped_slots=found["dropped_slots"],
            extra_pulses=found["extra_pulses"],
            unmatched_frames=found["unmatched_frames"],
            first_frame_time_s=float(times[0]) if n_frames else float("nan"),
        )
        if not report.ok:
            log.warning("%s: frame timing: %s", _name(f), describe(report))
        return times, flags, report


def describe(report: FrameTimingReport) -> str:
    """One line for logs and the run's event list."""
    parts = [f"{report.n_frames} frames, {report.n_pulses} pulses ({report.source})"]
    if report.dropped_slots:
        parts.append(f"{len(report.dropped_slots)} dropped slots at {report.dropped_slots[:10]}")
    if report.extra_pulses:
        parts.append(f"{report.extra_pulses} extra pulses")
    if report.unmatched_frames:
        parts.append(f"{report.unmatched_frames} frames without a pulse")
    parts.append(f"clock mismatch {report.clock_mismatch_ppm:+.1f} ppm")
    return "; ".join(parts)


def write_frame_timing(
    target: str | Path | h5py.File, times_s: np.ndarray, flags: np.ndarray, report: FrameTimingReport
) -> None:
    """Store the times, flags and report in ``/camera/timing`` of a run (path or file open for writing).

    Replaces an earlier ``/camera/timing``. A path is opened read-write; the run keeps its status.
    """
    if isinstance(target, (str, Path)):
        with h5py.File(target, "r+") as f:
            write_frame_timing(f, times_s, flags, report)
        return
    camera = target.require_group("camera")
    if "timing" in camera:
        del camera["timing"]
    group = camera.create_group("timing")
    t = group.create_dataset("frame_time_s", data=np.asarray(times_s, dtype=np.float64))
    t.attrs["units"] = "s"
    t.attrs["clock"] = "daq" if report.source == "exposure_pulses" else "camera (trigger + index / rate)"
    fl = group.create_dataset("flags", data=np.asarray(flags, dtype=np.uint8))
    fl.attrs["units"] = "bits"
    fl.attrs["bits"] = ", ".join(f"{bit}={name}" for bit, name in FLAG_NAMES.items())
    for key, value in asdict(report).items():
        group.attrs[key] = np.asarray(value, dtype=np.int64) if key == "dropped_slots" else value
    group.attrs["summary"] = describe(report)
    group.attrs["computed_utc"] = utc_now()
    target.flush()


def _name(f: h5py.File | h5py.Group) -> str:
    return str(getattr(f.file, "filename", "run"))
