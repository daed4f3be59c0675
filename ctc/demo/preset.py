"""The demo's presets: how big a campaign it records and processes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DemoPreset:
    """One size of the demo campaign."""

    name: str
    views_deg: tuple[float, ...]
    calibration_images: int
    unforced_frames: int
    forced_frames: int
    voxels_per_mm: float
    phases: int = 12
    target_spin_ratio: float = 1.0
    amplitude_pa: float = 400.0
    iterations: int = 5
    frame_source_voxels_per_mm: float = 2.0
    disk_needed_gb: float = 1.0
    dark_frames: int = 32
    """Per view: dark frames (lens capped) and background frames (flame out)."""
    flat_frames_per_level: int = 64
    """The campaign's flat run: frames at each of its six gate widths."""
    cool_down_s: float = 30.0
    """The simulated rig's cool-down between views, s of simulated time (the embedded rig keeps the
    thesis's 10 minutes): simulated time costs real time, and a simulated rig does not get hot."""

    @property
    def arc_deg(self) -> float:
        return max(self.views_deg) - min(self.views_deg)


def _views(first: float, last: float, step: float) -> tuple[float, ...]:
    return tuple(float(a) for a in np.arange(first, last + step / 2, step))


PRESETS: dict[str, DemoPreset] = {
    "default": DemoPreset(
        "default",
        _views(-60, 60, 10),
        calibration_images=3,
        unforced_frames=50,
        forced_frames=1200,
        voxels_per_mm=4.0,
        disk_needed_gb=2.0,
    ),
    "smoke": DemoPreset(
        "smoke",
        (-60.0, 0.0, 60.0),
        calibration_images=2,
        unforced_frames=20,
        forced_frames=240,
        voxels_per_mm=1.5,
        phases=6,
        iterations=3,
        frame_source_voxels_per_mm=1.0,
        dark_frames=8,
        flat_frames_per_level=8,
        cool_down_s=5.0,
    ),
    "full": DemoPreset(
        "full",
        _views(-70, 70, 10),
        calibration_images=50,
        unforced_frames=1000,
        forced_frames=20000,
        voxels_per_mm=8.0,
        frame_source_voxels_per_mm=4.0,
        disk_needed_gb=160.0,
        dark_frames=100,
        flat_frames_per_level=200,
    ),
}
"""``default`` (13 views over 120 degrees, reduced frame counts, 4 voxels/mm: minutes), ``smoke`` (for the
tests: minutes on 2 cores, 4.7 min of wall time at load 20) and ``full`` (the thesis's campaign: 15 views, 1000 + 20000 frames per view, 8 voxels/mm;
about 160 GB of disk)."""
