"""Cameras of the thesis phantom set-up and of the campaign, shared by the calibration tests."""

from __future__ import annotations

import numpy as np
from recon_setup import phantom_camera  # noqa: F401  (re-exported for the calibration tests)

from reconstruction.calibration import volume_points
from reconstruction.cameras.pinhole import PinholeCamera

# thesis 2.1 / docs/conventions.md: 1000 mm, f = 30 mm, 1 x 1 mm sensor (2.5 um pixels), 400 x 400 px, pp (200, 200)
PHANTOM_VOLUME_POINTS = volume_points((-6.0, 6.0), (-7.0, 7.0), (-6.0, 6.0), 7)


def experiment_camera(theta_deg: float, aim_y_mm: float = 25.0) -> PinholeCamera:
    """The campaign camera: 600 mm from the axis, about 7 px/mm, 640 x 400 px (20 um pixels)."""
    t = np.radians(theta_deg)
    return PinholeCamera.look_at(
        (600 * np.sin(t), aim_y_mm, 600 * np.cos(t)),
        (0.0, aim_y_mm, 0.0),
        focal_length_mm=84.0,
        pixel_pitch_mm=0.02,
        image_shape=(400, 640),
    )
