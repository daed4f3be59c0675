"""Disk pre-flight: a sitting starts only when the campaign folder's disk holds the view's remaining runs.

The size of a run is what its run file stores (``docs/run-file.md``): the frames (uint16) and their
per-frame times and signal (float64 each); with pressure, the sensors' volts (float64), their pascals
(float32) and the exposure pulses (float64) for the recording plus ``DAQ_MARGIN_S``. The margin covers
the small groups (events, MFC readings, forcing, attributes) and the campaign log:
:data:`MARGIN_FRACTION` of the runs plus :data:`MARGIN_BYTES`.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Iterable
from pathlib import Path

from acquisition.recording import DAQ_MARGIN_S, RunRequest
from foundation.errors import CtcError

MARGIN_FRACTION = 0.05
MARGIN_BYTES = 64 * 2**20


class DiskSpaceError(CtcError):
    """The campaign folder's disk cannot hold the runs still to record."""


def run_bytes(request: RunRequest) -> int:
    """Bytes the run file of ``request`` needs (frames, times, signal, pressures)."""
    cols, rows = request.resolution
    size = request.frames * (rows * cols * 2 + 2 * 8)
    if request.pressure_sample_rate_hz is not None:
        samples = math.ceil(
            (request.frames / request.frame_rate_hz + DAQ_MARGIN_S) * request.pressure_sample_rate_hz
        )
        size += samples * (len(request.pressure_channels) * (8 + 4) + 8)
    return size


def needed_bytes(requests: Iterable[RunRequest]) -> int:
    """Bytes for every run of ``requests`` plus the margin."""
    runs = sum(run_bytes(r) for r in requests)
    return int(runs * (1 + MARGIN_FRACTION)) + MARGIN_BYTES


def check_free_space(folder: Path, needed: int, what: str) -> None:
    """Refuse, with the numbers, when ``folder``'s disk has less than ``needed`` bytes free."""
    free = shutil.disk_usage(folder).free
    if free < needed:
        raise DiskSpaceError(
            f"{what} need {needed / 1e6:.0f} MB of disk in {folder} (the runs plus a margin of "
            f"{MARGIN_FRACTION:.0%} + {MARGIN_BYTES / 1e6:.0f} MB); it has {free / 1e6:.0f} MB free"
        )
