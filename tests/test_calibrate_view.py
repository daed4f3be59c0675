"""Calibration from rendered plate images: the thesis phantom set-up, the campaign camera, bad views."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_setup import PHANTOM_VOLUME_POINTS, experiment_camera, phantom_camera

from reconstruction.calibration import (
    PLATES,
    CalibrationError,
    DualPlanePlate,
    PlatePlacement,
    calibrate_view,
    fit_camera,
    reprojection_error,
    volume_points,
)
from reconstruction.cameras.pinhole import PinholeCamera
from reconstruction.cameras.polynomial import PolynomialCamera
from sim.plate import defocus_sigma, render_plate, uneven_illumination

PHANTOM_PLATE = PLATES["phantom-fine"]
DESIGN_PLATE = PLATES["design-dual-plane"]
CAMPAIGN_PLACEMENT = PlatePlacement((0.0, 25.0, 0.0))  # plate centre 25 mm above the dump plane


def mean_image(camera, plate, placement=None, seed=0, **kw):
    """A mean calibration image: uneven lighting, slight blur, the noise left after averaging frames."""
    kw.setdefault("blur_sigma_px", 0.8)
    kw.setdefault("illumination", uneven_illumination(camera.image_shape, gradient=0.6, vignetting=0.3))
    kw.setdefault("supersample", 3)
    return render_plate(camera, plate, placement, noise_std=2.0, rng=np.random.default_rng(seed), **kw)


def assert_identities_right(calibration, camera, tol_px=0.3):
    for obs in calibration.observations:
        assert np.max(np.linalg.norm(camera.project(obs.dots.world_mm) - obs.image_px, axis=1)) < tol_px


@pytest.mark.parametrize("theta_deg", [-60.0, -30.0, 0.0, 30.0, 60.0])
def test_phantom_setup_views_over_120_degrees(theta_deg: float) -> None:
    truth = phantom_camera(theta_deg)
    cal = calibrate_view(
        mean_image(truth, PHANTOM_PLATE, seed=int(theta_deg) + 60),
        PHANTOM_PLATE,
        view=f"theta={theta_deg:+.0f}",
    )
    assert isinstance(cal.camera, PolynomialCamera) and cal.camera.z_order == 1
    assert_identities_right(cal, truth)
    counts = cal.observations[0].count_by_plane()
    assert counts["front"] > 200 and counts["back"] > 200
    assert cal.report.rms_px < 0.05
    accuracy = reprojection_error(cal.camera, truth, PHANTOM_VOLUME_POINTS)
    assert accuracy.rms_px < 0.2  # the calibration criterion, on a grid filling the 12 x 14 x 12 mm volume
    pinhole = fit_camera(cal.observations, truth.image_shape, model="pinhole")
    assert isinstance(pinhole.camera, PinholeCamera)
    assert reprojection_error(pinhole.camera, truth, PHANTOM_VOLUME_POINTS).rms_px < 0.05


def test_plate_traverse_allows_quadratic_z_and_removes_the_extrapolation_error() -> None:
    truth = phantom_camera(60.0)
    placements = [PlatePlacement((0.0, 0.0, z)) for z in (-5.0, 0.0, 5.0)]
    images = [mean_image(truth, PHANTOM_PLATE, p, seed=k) for k, p in enumerate(placements)]
    cal = calibrate_view(images, PHANTOM_PLATE, placements=placements, view="theta=+60 traverse")
    assert cal.camera.z_order == 2 and len(cal.observations) == 3
    assert_identities_right(cal, truth)
    assert reprojection_error(cal.camera, truth, PHANTOM_VOLUME_POINTS).rms_px < 0.05


@pytest.mark.parametrize("theta_deg", [0.0, 40.0])
def test_campaign_camera_calibrates(theta_deg: float) -> None:
    """600 mm, about 7 px/mm, 640 x 400 px: the plate overfills the image vertically."""
    truth = experiment_camera(theta_deg)
    blur = defocus_sigma(truth.centre_mm, 600.0, sigma_per_mm_px=0.1, sigma_in_focus_px=0.7)
    image = mean_image(truth, DESIGN_PLATE, CAMPAIGN_PLACEMENT, blur_sigma_px=blur)
    cal = calibrate_view(image, DESIGN_PLATE, placements=CAMPAIGN_PLACEMENT, view=f"theta={theta_deg:+.0f}")
    assert_identities_right(cal, truth)
    assert len(cal.observations[0].dots) > 60 and cal.report.rms_px < 0.1
    near_plate = volume_points((-20.0, 20.0), (5.0, 45.0), (-6.0, 6.0), 7)
    assert reprojection_error(cal.camera, truth, near_plate).rms_px < 0.2


def test_wide_view_with_part_of_the_plate_lost() -> None:
    """70 degrees: the far side defocused, a third of the image hidden, the plate cut by the frame."""
    truth = experiment_camera(70.0)
    blur = defocus_sigma(truth.centre_mm, 600.0, sigma_per_mm_px=0.1, sigma_in_focus_px=0.7)
    image = mean_image(
        truth, DESIGN_PLATE, CAMPAIGN_PLACEMENT, blur_sigma_px=blur, occlude_px=[(0, 400, 430, 640)]
    )
    cal = calibrate_view(
        image, DESIGN_PLATE, placements=CAMPAIGN_PLACEMENT, view="theta=+70", view_angle_deg=70.0
    )
    assert_identities_right(cal, truth, tol_px=1.0)
    counts = cal.observations[0].count_by_plane()
    assert counts["front"] >= 10 and counts["back"] >= 10 and cal.report.rms_px < 0.2
    assert np.all(cal.image_px[:, 0] < 430)


def test_too_few_dots_is_refused_naming_the_view() -> None:
    truth = experiment_camera(0.0)
    image = mean_image(
        truth, DESIGN_PLATE, CAMPAIGN_PLACEMENT, occlude_px=[(0, 400, 0, 250), (0, 400, 330, 640)]
    )
    with pytest.raises(CalibrationError, match=r"view 'theta=\+00'.*dots"):
        calibrate_view(image, DESIGN_PLATE, placements=CAMPAIGN_PLACEMENT, view="theta=+00")
    blank = np.full(truth.image_shape, 20.0)
    with pytest.raises(CalibrationError, match=r"view 'theta=\+10': found 0 dots"):
        calibrate_view(blank, DESIGN_PLATE, view="theta=+10")


def test_operator_origin_on_a_plate_without_marker() -> None:
    plate = DualPlanePlate(
        **{**PHANTOM_PLATE.to_dict(), "origin_marker_diameter_mm": None, "name": "no-marker"}
    )
    truth = phantom_camera(-30.0)
    image = mean_image(truth, plate)
    with pytest.raises(CalibrationError, match="has no origin marker; give origin_px"):
        calibrate_view(image, plate, view="theta=-30")
    origin, x_next, y_next = truth.project(np.array([[0.0, 0, 0], [2.0, 0, 0], [0, 2.0, 0]])) + 1.5  # clicked
    for hints in (
        {"origin_px": origin},
        {"origin_px": origin, "x_neighbour_px": x_next, "y_neighbour_px": y_next},
    ):
        cal = calibrate_view(image, plate, view="theta=-30", **hints)
        assert_identities_right(cal, truth)
        assert reprojection_error(cal.camera, truth, PHANTOM_VOLUME_POINTS).rms_px < 0.2


def test_bad_arguments_are_refused() -> None:
    truth = phantom_camera(0.0)
    image = mean_image(truth, PHANTOM_PLATE)
    with pytest.raises(CalibrationError, match="model = 'tsai' is not one of"):
        calibrate_view(image, PHANTOM_PLATE, model="tsai")
    with pytest.raises(CalibrationError, match="mixed sizes"):
        calibrate_view([image, image[:300]], PHANTOM_PLATE)
    with pytest.raises(CalibrationError, match="2 images but 1 plate placements"):
        calibrate_view([image, image], PHANTOM_PLATE, placements=[PlatePlacement()])
    with pytest.raises(CalibrationError, match="unknown plate spec 'lavision-11'"):
        __import__("reconstruction.calibration", fromlist=["plate_by_name"]).plate_by_name("lavision-11")


def test_spurious_spots_are_not_taken_for_dots() -> None:
    """Dust or reflections: spots between the lattice sites are never identified; a spot on a dot shifts
    its centre, and the robust fit rejects it."""
    truth = phantom_camera(30.0)
    image = mean_image(truth, PHANTOM_PLATE)
    rng = np.random.default_rng(5)
    v, u = np.mgrid[0:400, 0:400]
    for cu, cv in rng.uniform(60, 340, (15, 2)):
        image += 150.0 * np.exp(-((u - cu) ** 2 + (v - cv) ** 2) / (2 * 1.5**2))
    cal = calibrate_view(image, PHANTOM_PLATE, view="theta=+30 dusty")
    assert_identities_right(cal, truth, tol_px=3.0)  # the right dots, some with a spot on them
    off = np.linalg.norm(truth.project(cal.world_mm) - cal.image_px, axis=1) > 0.3
    assert off.any() and np.all(cal.report.weights[off] == 0)
    assert reprojection_error(cal.camera, truth, PHANTOM_VOLUME_POINTS).rms_px < 0.2


def test_plate_turned_to_face_a_wide_view_and_a_two_orientation_fit() -> None:
    """The remedy for the wide views: the plate yawed to face the camera, fitted in the global
    frame together with the main orientation."""
    truth = experiment_camera(70.0)
    turned = PlatePlacement((0.0, 25.0, 0.0), yaw_deg=70.0)
    image = mean_image(truth, DESIGN_PLATE, turned)
    cal = calibrate_view(image, DESIGN_PLATE, placements=turned, view="theta=+70 turned", view_angle_deg=70.0)
    assert_identities_right(cal, truth)
    assert abs(cal.observations[0].parallax_pitch) < 0.05  # seen face on
    main = calibrate_view(
        mean_image(truth, DESIGN_PLATE, CAMPAIGN_PLACEMENT, seed=1),
        DESIGN_PLATE,
        placements=CAMPAIGN_PLACEMENT,
        view_angle_deg=70.0,
    ).observations[0]
    both = fit_camera([main, cal.observations[0]], truth.image_shape, view="theta=+70 both")
    assert both.camera.z_order == 2  # two orientations give many distinct Z levels
    assert_identities_right(both, truth)
    near = volume_points((-20.0, 20.0), (5.0, 45.0), (-10.0, 10.0), 7)
    assert reprojection_error(both.camera, truth, near).rms_px < 0.2
