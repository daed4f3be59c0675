"""Refraction through the enclosure seen on the calibration plate (thesis 4.1.3, 5.2).

The same plate at the same placement imaged with and without the quartz enclosure: every dot
identified in both images gives a displacement arrow (figure 5.4). Each image is also calibrated with
polynomial orders 2 to 5 (the thesis fitted order 3 only and asked about the others): the fit residual
on the plate's dots (figure 5.3) per view angle, with and without the glass. The plate covers only part
of the image; outside the convex hull of its dots a calibration extrapolates. When the true camera is
known (simulation), the error of each fit is also measured on the reconstruction volume, split into the
points whose image lies inside the plate's hull and those outside it (the extrapolation region).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from matplotlib.path import Path as PolygonPath
from scipy.spatial import ConvexHull

from reconstruction.calib_diagnostics.accuracy import accuracy_points
from reconstruction.calibration.view import PlateObservation, fit_camera
from reconstruction.cameras.errors import CalibrationError

ORDERS = (2, 3, 4, 5)


@dataclass(frozen=True)
class DisplacementMap:
    """Per dot seen with and without the glass: position without (px) and displacement (px)."""

    view_angle_deg: float
    without_px: np.ndarray  # (K, 2)
    displacement_px: np.ndarray  # (K, 2)
    hull_px: np.ndarray  # (H, 2) the plate's dots' convex hull in the image (without the glass)

    @property
    def rms_px(self) -> float:
        return float(np.sqrt(np.mean(np.sum(self.displacement_px**2, axis=1))))


@dataclass(frozen=True)
class OrderResidual:
    """One fit of one image: order, fit residual on the dots, and (if known) volume errors."""

    view_angle_deg: float
    enclosure: bool
    order: int
    fit_rms_px: float
    inside_rms_px: float = float("nan")
    outside_rms_px: float = float("nan")
    refused: str = ""


@dataclass(frozen=True)
class RefractionResult:
    maps: list[DisplacementMap]
    residuals: list[OrderResidual] = field(default_factory=list)


def displacement_map(
    with_glass: PlateObservation, without_glass: PlateObservation, view_angle_deg: float
) -> DisplacementMap:
    """Arrows from each dot's position without the glass to its position with it (matched by identity)."""
    index = {key: k for k, key in enumerate(without_glass.dots.keys())}
    pairs = [(index[key], k) for k, key in enumerate(with_glass.dots.keys()) if key in index]
    if len(pairs) < 3:
        raise CalibrationError(
            f"refraction at theta = {view_angle_deg:+g}: only {len(pairs)} dots identified in both images"
        )
    a, b = np.array(pairs).T
    without = without_glass.image_px[a]
    hull = without_glass.image_px[ConvexHull(without_glass.image_px).vertices]
    return DisplacementMap(view_angle_deg, without, with_glass.image_px[b] - without, hull)


def order_residuals(
    observations: Sequence[PlateObservation],
    image_shape,
    view_angle_deg: float,
    enclosure: bool,
    *,
    truth=None,
    orders: Sequence[int] = ORDERS,
) -> list[OrderResidual]:
    """Fit each polynomial order to the observation(s) of one view; refusals are kept with their reason."""
    out = []
    hull = np.vstack([o.image_px for o in observations])
    hull_path = PolygonPath(hull[ConvexHull(hull).vertices])
    if truth is not None:
        pts, uv = accuracy_points(truth)
        inside = hull_path.contains_points(uv)
    for order in orders:
        try:
            cal = fit_camera(observations, image_shape, order=order, view=f"theta={view_angle_deg:+g}")
        except CalibrationError as exc:
            out.append(OrderResidual(view_angle_deg, enclosure, order, float("nan"), refused=str(exc)))
            continue
        rin = rout = float("nan")
        if truth is not None:
            d = np.linalg.norm(cal.camera.project(pts) - uv, axis=1)
            rin = float(np.sqrt(np.mean(d[inside] ** 2))) if inside.any() else float("nan")
            rout = float(np.sqrt(np.mean(d[~inside] ** 2))) if (~inside).any() else float("nan")
        out.append(OrderResidual(view_angle_deg, enclosure, order, cal.report.rms_px, rin, rout))
    return out
