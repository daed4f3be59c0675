"""The validity gate: a run is ``complete`` only if its data is good; otherwise it is closed ``invalid``.

Pure functions over what a run recorded (no files, no devices), so each rule is tested directly:

- a hot run (unforced, forced): the flame was present throughout (the flame monitor's samples, when
  there is a flame monitor record; ``None``: decided from the images alone); every frame carries flame
  signal (:func:`flame_signal_counts` above the view's dark and background frames' own signal by
  :attr:`ValidityLimits.flame_margin_counts`), the count of flameless frames is recorded; the requested frames are present and every dropped frame is explained by
  the exposure pulses; the pressures are present, unclipped and of the expected sample count;
- a calibration run: the plate is seen (at least :attr:`ValidityLimits.min_plate_dots` dots detected in
  its mean image).

The flame signal of a frame is its bright-pixel level above its dark-and-background level: the 99th
percentile of the frame's pixels minus their median (the flame covers less than half of the frame, so
the median is the dark offset plus the background glow; the 99th percentile is the flame's counts when a
flame is imaged and read noise, when none is). Pixels are sampled on a regular sub-grid (every
:data:`SIGNAL_STRIDE_PX`-th row and column), which keeps the statistic cheap enough to take on every
downloaded chunk.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import Field, NonNegativeInt, PositiveFloat, PositiveInt

from foundation.config.base import Section

SIGNAL_STRIDE_PX = 4
"""Pixel sub-sampling of :func:`flame_signal_counts` (rows and columns)."""
SIGNAL_PERCENTILE = 99.0


class ValidityLimits(Section):
    """Thresholds of the validity gate (the plan's ``[validity]`` table)."""

    flame_margin_counts: PositiveFloat = Field(
        200.0,
        description="a frame carries flame signal when its signal exceeds the dark and background level "
        "(the view's dark and background runs' signal, when recorded) by this, counts",
    )
    max_flameless_frames: NonNegativeInt = Field(
        0, description="flameless frames a complete hot run may hold"
    )
    min_plate_dots: PositiveInt = Field(
        10,
        description="dots a calibration run's mean image must show (the design plate has 221 in a "
        "640x400 view; an image without the plate shows none)",
    )
    clip_fraction: float = Field(
        0.999, gt=0.0, le=1.0, description="a pressure sample at this fraction of the DAQ range is clipped"
    )


@dataclass(frozen=True)
class Verdict:
    """The gate's decision: no reasons means valid."""

    reasons: tuple[str, ...] = ()
    flameless_frames: int | None = None
    """Hot runs: frames without flame signal."""

    @property
    def valid(self) -> bool:
        return not self.reasons


def flame_signal_counts(frames: np.ndarray) -> np.ndarray:
    """(n,) flame signal of each frame (n, rows, cols), counts: 99th percentile minus median of its
    pixels on the sub-grid (see the module docstring)."""
    frames = np.asarray(frames)
    if frames.ndim == 2:
        frames = frames[np.newaxis]
    sample = frames[:, ::SIGNAL_STRIDE_PX, ::SIGNAL_STRIDE_PX].reshape(frames.shape[0], -1).astype(np.float32)
    high, mid = np.percentile(sample, [SIGNAL_PERCENTILE, 50.0], axis=1)
    return (high - mid).astype(np.float64)


def _flame_monitor_reasons(flame_samples: Sequence[tuple[float, bool]]) -> list[str]:
    if not flame_samples:
        return ["the flame monitor has no samples over the run"]
    out = [t for t, seen in flame_samples if not seen]
    if not out:
        return []
    return [f"the flame monitor saw no flame in {len(out)} of {len(flame_samples)} samples "
            f"(first at t = {out[0]:.2f} s)"]  # fmt: skip


def judge_hot_run(
    *,
    frame_signal_counts: np.ndarray,
    requested_frames: int,
    frames_without_pulse: int,
    pressure_samples: int | None,
    expected_pressure_samples: int,
    pressure_peak_v: float,
    range_v: float,
    flame_samples: Sequence[tuple[float, bool]] | None,
    background_signal_counts: float = 0.0,
    limits: ValidityLimits | None = None,
) -> Verdict:
    """Judge a hot run from what it recorded.

    ``frame_signal_counts``: :func:`flame_signal_counts` of every frame held; ``frames_without_pulse``:
    frames the exposure pulses do not explain; ``pressure_samples``: rows of ``/daq/pressure_pa`` (None:
    missing); ``pressure_peak_v``: the largest absolute sensor volts recorded; ``flame_samples``: the
    flame monitor's ``(time_s, flame seen)`` over the run, or None when there is no such record;
    ``background_signal_counts``: the signal of the view's dark and background frames (0 without them).
    """
    limits = limits or ValidityLimits()
    reasons: list[str] = []
    if flame_samples is not None:
        reasons += _flame_monitor_reasons(flame_samples)
    signal = np.asarray(frame_signal_counts, dtype=float)
    threshold = background_signal_counts + limits.flame_margin_counts
    dark = ~(signal > threshold)
    flameless = int(np.count_nonzero(dark))
    if signal.size != requested_frames:
        reasons.append(f"{signal.size} frames held, {requested_frames} requested")
    if flameless > limits.max_flameless_frames:
        first = int(np.flatnonzero(dark)[0])
        reasons.append(
            f"{flameless} of {signal.size} frames carry no flame signal (first: frame {first}; at most "
            f"{limits.flame_margin_counts:g} counts above the dark and background level of "
            f"{background_signal_counts:g})"
        )
    if frames_without_pulse:
        reasons.append(f"{frames_without_pulse} frames are not explained by the exposure pulses")
    if pressure_samples is None:
        reasons.append("no pressure record (/daq/pressure_pa missing)")
    elif pressure_samples != expected_pressure_samples:
        reasons.append(
            f"pressure record holds {pressure_samples} samples, {expected_pressure_samples} expected"
        )
    if pressure_peak_v >= limits.clip_fraction * range_v:
        reasons.append(f"pressure clipped: {pressure_peak_v:.3f} V at the DAQ range of +-{range_v:g} V")
    return Verdict(tuple(reasons), flameless)


def judge_calibration_run(dots_found: int, limits: ValidityLimits | None = None) -> Verdict:
    """A calibration run is valid when its mean image shows at least ``min_plate_dots`` dots."""
    limits = limits or ValidityLimits()
    if dots_found >= limits.min_plate_dots:
        return Verdict()
    return Verdict((f"calibration plate not seen: {dots_found} dots found in the mean image, at least "
                    f"{limits.min_plate_dots} needed",))  # fmt: skip
