"""The disk ``ctc process`` will need, estimated before it starts from the campaign's frame size and the
configuration: the volumes (mean and every phase bin, float32 on the grid) twice, in ``results.h5`` and
as cached pieces; per view the cached and stored averages (the mean and every bin's mean image, float64)
and per-frame phases. The raw frames are read, never copied."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from foundation.run_reader import RunReader
from reconstruction.pipeline.config import ProcessConfig
from reconstruction.pipeline.volumes import grid_of


def needed_bytes(forced_paths: Sequence[Path], config: ProcessConfig) -> int:
    """Bytes the results file and the cache of processing ``forced_paths`` will take, about."""
    n_bins = config.phase.bins * config.phase.nodal_bins
    volumes = (n_bins + 1) * int(np.prod(grid_of(config).shape)) * 4 * 2
    views = 0
    for path in forced_paths:
        with RunReader(path) as run:
            frames = run.frames(required=False)
            n, (rows, cols) = frames.count, frames.image_shape
        views += 2 * (n_bins + 2) * rows * cols * 8 + n * 16
    return volumes + views
