"""The thesis's two-plane line-of-sight model: fit from a rendered plate, inversion, rational form."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_setup import PHANTOM_VOLUME_POINTS, phantom_camera

from reconstruction.calibration import PLATES, calibrate_view, reprojection_error
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.two_plane import TwoPlaneCamera
from sim.plate import render_plate


@pytest.mark.parametrize("theta_deg", [0.0, 60.0])
def test_two_plane_model_from_a_rendered_plate(theta_deg: float) -> None:
    truth = phantom_camera(theta_deg)
    plate = PLATES["phantom-fine"]
    image = render_plate(
        truth, plate, blur_sigma_px=0.8, noise_std=2.0, rng=np.random.default_rng(0), supersample=3
    )
    cal = calibrate_view(image, plate, model="two_plane", view=f"theta={theta_deg:+.0f}")
    cam = cal.camera
    assert isinstance(cam, TwoPlaneCamera) and cal.report.rms_px < 0.05
    # straight lines of sight extrapolate well: the whole 12 x 14 x 12 mm volume from planes 2 mm apart
    assert reprojection_error(cam, truth, PHANTOM_VOLUME_POINTS).rms_px < 0.05
    point = np.array([[1.0, 2.0, 5.0]])
    origin, direction = cam.line_of_sight(truth.project(point))
    v = point[0] - origin[0]
    assert np.linalg.norm(v - (v @ direction[0]) * direction[0]) < 0.005  # mm
    rational = cam.as_rational()
    assert (
        np.max(np.abs(rational.evaluate(PHANTOM_VOLUME_POINTS) - cam.project(PHANTOM_VOLUME_POINTS))) < 0.05
    )
    assert cam.rational_error_px < 0.2  # the largest deviation, at corners of the extended grid


def test_two_plane_model_needs_exactly_two_levels() -> None:
    truth = phantom_camera(0.0)
    g = np.linspace(-10, 10, 8)
    world = np.stack(np.meshgrid(g, g, [0.0, -2.0, 4.0], indexing="ij"), axis=-1).reshape(-1, 3)
    with pytest.raises(CalibrationError, match="exactly two Z levels .* the data have 3"):
        TwoPlaneCamera.fit(world, truth.project(world), truth.image_shape)
