"""Final treatment of reconstructed volumes, as the thesis applied it (4.6): smoothing and scaling."""

from __future__ import annotations

import numpy as np
import scipy.ndimage

from reconstruction.errors import ReconstructionError


def smooth(volume: np.ndarray, sigma_voxels: float = 2.0) -> np.ndarray:
    """Gaussian-smoothed copy (float32) of ``volume``; ``sigma_voxels`` >= 0 (0 returns a copy)."""
    if not (np.isfinite(sigma_voxels) and sigma_voxels >= 0):
        raise ReconstructionError(f"smooth: sigma_voxels = {sigma_voxels!r} must be >= 0")
    vol = np.asarray(volume, dtype=np.float32)
    if sigma_voxels == 0:
        return vol.copy()
    return scipy.ndimage.gaussian_filter(vol, sigma=float(sigma_voxels), mode="constant")


def scale_to_max(volume: np.ndarray, maximum: float = 100.0) -> np.ndarray:
    """Copy of ``volume`` scaled so its largest value is ``maximum``."""
    vol = np.asarray(volume, dtype=np.float32)
    peak = float(vol.max()) if vol.size else 0.0
    if not peak > 0:
        raise ReconstructionError(f"scale_to_max: the volume's maximum is {peak}; nothing to scale")
    return vol * np.float32(maximum / peak)
