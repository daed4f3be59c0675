"""Scoring the demo's reconstructions against the simulator's true flame.

The simulated camera logs the true flame of every frame it serves (``FlameFrames.truth_log``: view
angle, frame times, the four coefficients of :class:`sim.flame.VFlame`). The truth of a phase bin is
the true field averaged over the frames the pipeline put in that bin, over every view used; the field
is linear in the coefficients, so that is the field of the bins' mean coefficients, evaluated on the
reconstruction's own grid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from foundation.layout import view_dir_name
from reconstruction import Grid, quality
from sim.flame import VFlame, combine
from sim.flame_camera import TruthRecord


@dataclass(frozen=True)
class Scores:
    """Q of the mean and of each phase volume against the simulator's truth."""

    q_mean: float
    q_bins: list[float]
    """NaN for a bin that was not reconstructed."""
    frames_per_bin: list[int]


def forced_coefficients(truth_log: list[TruthRecord], view_angle_deg: float, n_frames: int) -> np.ndarray:
    """The coefficients ``(n_frames, 4)`` of the last ``n_frames`` forced frames served at a view."""
    records = [r for r in truth_log if abs(r.view_angle_deg - view_angle_deg) < 1e-6 and r.freq_hz > 0]
    coefficients = np.concatenate([r.coefficients for r in records]) if records else np.zeros((0, 4))
    if coefficients.shape[0] < n_frames:
        raise ValueError(
            f"the simulator served {coefficients.shape[0]} forced frames at {view_angle_deg:+g} deg, "
            f"the run has {n_frames}"
        )
    return coefficients[-n_frames:]


def forcing_frequency(truth_log: list[TruthRecord]) -> float:
    """The forcing frequency of the forced frames served."""
    freqs = {round(r.freq_hz, 3) for r in truth_log if r.freq_hz > 0}
    if len(freqs) != 1:
        raise ValueError(f"expected one forcing frequency in the simulator's log, found {sorted(freqs)}")
    return freqs.pop()


def score(results_path: Path, truth_log: list[TruthRecord], flame: VFlame) -> Scores:
    """Q of the results file's mean and phase volumes against the truth of the frames in each bin."""
    return score_against(
        results_path,
        lambda angle, n: forced_coefficients(truth_log, angle, n),
        flame,
        forcing_frequency(truth_log),
    )


def score_against(
    results_path: Path, coefficients_of: Callable[[float, int], np.ndarray], flame: VFlame, freq_hz: float
) -> Scores:
    """Q of the results file's volumes against the truth, ``coefficients_of(view angle, frames)`` giving
    the true coefficients ``(frames, 4)`` of each view's forced frames in order (the simulator's log, or
    regenerated from the run files: ``ctc/sim_truth.py``)."""
    with h5py.File(results_path, "r") as f:
        g = f["grid"].attrs
        grid = Grid(tuple(g["x_mm"]), tuple(g["y_mm"]), tuple(g["z_mm"]), float(g["voxels_per_mm"]))
        mean_volume = f["volumes/mean"][...]
        bins = f["volumes/bins"]
        volumes = bins[...]
        reconstructed = bins.attrs.get("reconstructed", np.ones(volumes.shape[0], bool))
        per_view = {}
        for angle in f["views/angle_deg"][...]:
            group = f[f"views/phases/{view_dir_name(float(angle))}"]
            per_view[float(angle)] = group["bin_index"][...]
    n_bins = volumes.shape[0]
    sums = np.zeros((n_bins, 4))
    counts = np.zeros(n_bins, int)
    for angle, bin_index in per_view.items():
        coefficients = coefficients_of(angle, bin_index.size)
        for k in range(n_bins):
            chosen = bin_index == k
            sums[k] += coefficients[chosen].sum(axis=0)
            counts[k] += int(chosen.sum())
    basis = flame.basis(grid, freq_hz)
    q_bins = []
    for k in range(n_bins):
        if counts[k] == 0 or not reconstructed[k]:
            q_bins.append(float("nan"))
            continue
        q_bins.append(quality(volumes[k], combine(basis, sums[k] / counts[k])))
    q_mean = quality(mean_volume, combine(basis, sums.sum(axis=0) / max(1, counts.sum())))
    return Scores(q_mean, q_bins, counts.tolist())
