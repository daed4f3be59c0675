"""Calibration accuracy against a known camera: reprojection differences on points filling a volume.

The fit residual on the plate dots says how well the model fits the dots; what the reconstruction needs
is how well it maps the *volume*, extrapolation included. With simulated images the true camera is known,
so :func:`reprojection_error` measures that directly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def volume_points(
    x_mm: Sequence[float], y_mm: Sequence[float], z_mm: Sequence[float], points_per_axis: int = 9
) -> np.ndarray:
    """A regular grid (N, 3) of points filling the box ``x_mm x y_mm x z_mm`` (corners included)."""
    axes = [np.linspace(lo, hi, points_per_axis) for lo, hi in (x_mm, y_mm, z_mm)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@dataclass(frozen=True)
class ReprojectionError:
    """Distances (px) between where a fitted and a reference camera put the same world points."""

    distances_px: np.ndarray

    @property
    def rms_px(self) -> float:
        return float(np.sqrt(np.mean(self.distances_px**2)))

    @property
    def max_px(self) -> float:
        return float(np.max(self.distances_px))


def reprojection_error(camera, reference, points_mm: np.ndarray) -> ReprojectionError:
    """How far ``camera`` projects ``points_mm`` (N, 3) from where ``reference`` does."""
    d = np.linalg.norm(camera.project(points_mm) - reference.project(points_mm), axis=1)
    return ReprojectionError(d)
