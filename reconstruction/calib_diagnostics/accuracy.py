"""Calibration accuracy against the true simulated camera over the reconstruction volume.

RMS reprojection error on a regular grid filling the reconstruction volume (docs/conventions.md: X +-20, Y 0..50,
Z +-20 mm) in the global frame, over the points the true camera sees in its image and that lie at least
``glass_clearance_mm`` inside the enclosure's inner surface: the volume reaches the glass on the outer
side, where no flame burns and where the refracted mapping bends sharply.
"""

from __future__ import annotations

import numpy as np

from reconstruction.calibration.accuracy import ReprojectionError, volume_points

RECONSTRUCTION_VOLUME_MM = ((-20.0, 20.0), (0.0, 50.0), (-20.0, 20.0))
GLASS_CLEARANCE_MM = 5.0


def accuracy_points(truth, *, points_per_axis: int = 9, glass_clearance_mm: float = GLASS_CLEARANCE_MM):
    """Grid points of the reconstruction volume that ``truth`` sees, clear of the glass."""
    pts = volume_points(*RECONSTRUCTION_VOLUME_MM, points_per_axis)
    enclosure = getattr(truth, "enclosure", None)
    if enclosure is not None:
        pts = pts[enclosure.radius_of(pts) <= enclosure.inner_radius_mm - glass_clearance_mm]
    uv = truth.project(pts)
    rows, cols = truth.image_shape
    seen = np.all(np.isfinite(uv), axis=1)
    seen &= (uv[:, 0] >= 0) & (uv[:, 0] <= cols - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= rows - 1)
    return pts[seen], uv[seen]


def volume_accuracy(camera, truth, **options) -> ReprojectionError:
    """Distances (px) between ``camera`` and ``truth`` on :func:`accuracy_points`."""
    pts, uv = accuracy_points(truth, **options)
    return ReprojectionError(np.linalg.norm(camera.project(pts) - uv, axis=1))
