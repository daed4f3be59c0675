"""Depth of field from a plate traverse (thesis 6.2.3), and which views it predicts to fail.

The plate, facing the camera, is moved through the volume along the viewing direction with the focus
kept; at each depth offset ``d`` the median edge-spread sigma of its dots
(:mod:`~reconstruction.calib_diagnostics.sharpness`) is measured. A thin lens gives a blur circle growing
linearly with the distance from focus, so ``sigma(d)^2 = sigma_0^2 + (k (d - d_0))^2`` (``sigma_0`` the
in-focus blur of the system, ``k`` px per mm, ``d_0`` the focus), fitted by least squares.

Prediction for a view at ``theta`` calibrated on a plate facing ``plate_yaw_deg``: a dot at plate
coordinate ``x`` lies ``x sin(theta - yaw)`` from the focal plane, so its blur is ``sigma(x sin(...))``; it
is resolvable while that stays below its foreshortened radius (``dot radius x scale x cos(theta - yaw)``,
measured limit: the detector found dots up to about 1.0-1.3 radii of blur). The view is predicted to fail
when fewer than ``MIN_DOTS`` of the dots in view stay resolvable.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from reconstruction.calib_diagnostics.sharpness import sharpness_map
from reconstruction.cameras.errors import CalibrationError

MIN_DOTS = 20
RESOLVABLE_RADII = 1.0


@dataclass(frozen=True)
class DepthOfField:
    offsets_mm: np.ndarray
    sigma_px: np.ndarray  # median edge sigma per traverse position
    sigma0_px: float
    k_px_per_mm: float
    focus_mm: float

    def sigma_at(self, depth_mm: np.ndarray) -> np.ndarray:
        return np.hypot(self.sigma0_px, self.k_px_per_mm * (np.asarray(depth_mm) - self.focus_mm))

    def depth_of_field_mm(self, max_sigma_px: float) -> float:
        """Total depth (mm) over which the blur stays below ``max_sigma_px``."""
        if max_sigma_px <= self.sigma0_px:
            return 0.0
        return 2.0 * float(np.sqrt(max_sigma_px**2 - self.sigma0_px**2)) / self.k_px_per_mm


def fit_depth_of_field(
    images: Sequence[np.ndarray], offsets_mm: Sequence[float], *, dots_bright: bool = True
) -> DepthOfField:
    """Blur against depth from a traverse (one image per offset along the viewing direction)."""
    if len(images) != len(offsets_mm) or len(images) < 3:
        raise CalibrationError(
            f"depth of field: {len(images)} images for {len(offsets_mm)} offsets; at least 3 positions needed"
        )
    d = np.asarray(offsets_mm, dtype=np.float64)
    s = np.array(
        [
            np.median(sharpness_map(im, dots_bright=dots_bright, name=f"offset {o:+g} mm").sigma_px)
            for im, o in zip(images, d, strict=True)
        ]
    )

    def residual(p):
        return np.hypot(p[0], p[1] * (d - p[2])) - s

    fit = least_squares(residual, [float(s.min()), 0.05, float(d[np.argmin(s)])])
    s0, k, f = fit.x
    return DepthOfField(d, s, abs(float(s0)), abs(float(k)), float(f))


@dataclass(frozen=True)
class ViewPrediction:
    view_angle_deg: float
    dots_in_view: int
    resolvable: int
    fails: bool


def predict_view(
    dof: DepthOfField,
    camera_dots_px: np.ndarray,
    plate_x_mm: np.ndarray,
    dot_radius_px: float,
    view_angle_deg: float,
    plate_yaw_deg: float = 0.0,
) -> ViewPrediction:
    """Predict whether the plate dots seen at ``camera_dots_px`` (those in view) stay resolvable.

    ``plate_x_mm``: each dot's plate x coordinate (from the plate spec and the nominal placement);
    ``dot_radius_px``: the dot radius seen face-on at the focus (dot diameter / 2 x px per mm).
    """
    rel = np.radians(view_angle_deg - plate_yaw_deg)
    depth = np.asarray(plate_x_mm) * np.sin(rel)
    limit = RESOLVABLE_RADII * dot_radius_px * abs(np.cos(rel))
    ok = dof.sigma_at(dof.focus_mm + depth) < limit
    n = int(np.count_nonzero(ok))
    return ViewPrediction(view_angle_deg, len(depth), n, n < MIN_DOTS)
