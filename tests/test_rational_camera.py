"""The rational polynomial camera (RPC): fit, rational form, serialisation, refusals, projector."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from _calib_setup import PHANTOM_VOLUME_POINTS, phantom_camera

from reconstruction import Grid, Projector
from reconstruction.calib_diagnostics.accuracy import (
    RECONSTRUCTION_VOLUME_MM,
    accuracy_points,
    volume_accuracy,
)
from reconstruction.calibration import volume_points
from reconstruction.cameras.base import Camera
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.io import camera_from_dict, read_camera_h5, write_camera_h5
from reconstruction.cameras.rational import RationalCamera
from sim.calib_scenes import rig_camera


def plate_points(z_levels, half_mm=15.0, n=12) -> np.ndarray:
    g = np.linspace(-half_mm, half_mm, n)
    return np.stack(np.meshgrid(g, g, z_levels, indexing="ij"), axis=-1).reshape(-1, 3)


def distorted(points: np.ndarray, truth) -> np.ndarray:
    """A pinhole's projection with a smooth lens distortion (so the rational fit is not degenerate)."""
    uv = truth.project(points)
    centre = np.array([truth.image_shape[1], truth.image_shape[0]]) / 2.0
    r2 = np.sum(((uv - centre) / 200.0) ** 2, axis=1, keepdims=True)
    return centre + (uv - centre) * (1.0 + 0.02 * r2)


@pytest.fixture(scope="module")
def traverse_fit():
    truth = phantom_camera(40.0)
    world = plate_points([-6.0, -8.0, 0.0, -2.0, 6.0, 4.0])
    return truth, world, RationalCamera.fit(world, distorted(world, truth), truth.image_shape)


def test_fit_follows_a_distorted_perspective(traverse_fit) -> None:
    truth, world, cam = traverse_fit
    assert isinstance(cam, Camera)
    assert (cam.order, cam.z_order, cam.denominator_order) == (3, 2, 2)
    assert cam.fit_report.rms_px < 1e-3 and cam.fit_report.n_outliers == 0
    err = np.linalg.norm(cam.project(PHANTOM_VOLUME_POINTS) - distorted(PHANTOM_VOLUME_POINTS, truth), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.01


def test_a_linear_denominator_holds_a_pinhole_exactly() -> None:
    truth = phantom_camera(-60.0)
    world = plate_points([0.0, -2.0])
    cam = RationalCamera.fit(world, truth.project(world), truth.image_shape)
    assert cam.denominator_order == 1  # the default: a quadratic one is not determined here (see below)
    err = np.abs(cam.project(PHANTOM_VOLUME_POINTS) - truth.project(PHANTOM_VOLUME_POINTS))
    assert np.max(err) < 1e-6  # outside the plate's two planes too: the perspective division is exact


def test_rational_form_matches_projection_off_centre(traverse_fit) -> None:
    _, _, cam = traverse_fit
    rm = cam.as_rational()
    assert np.any(rm.cw.ravel()[1:] != 0.0)
    q = np.random.default_rng(3).uniform(-20.0, 20.0, (40, 3)) + [5.0, -3.0, 2.0]
    assert np.max(np.abs(rm.evaluate(q) - cam.project(q))) < 1e-6


def test_json_and_hdf5_round_trip(traverse_fit, tmp_path) -> None:
    _, _, cam = traverse_fit
    loaded = camera_from_dict(cam.to_dict())
    assert isinstance(loaded, RationalCamera) and loaded.fit_summary["n_points"] == cam.fit_report.n_points
    with h5py.File(tmp_path / "cam.h5", "w") as f:
        write_camera_h5(f.create_group("theta_+040"), cam)
    with h5py.File(tmp_path / "cam.h5", "r") as f:
        assert f["theta_+040/denominator_coeffs"].attrs["units"].startswith("1 per normalised monomial")
        from_h5 = read_camera_h5(f["theta_+040"])
    for other in (loaded, from_h5):
        assert np.array_equal(other.project(PHANTOM_VOLUME_POINTS), cam.project(PHANTOM_VOLUME_POINTS))
    bad = cam.to_dict() | {"denominator_terms": [[0, 0, 9]]}
    with pytest.raises(Exception, match="denominator_terms"):
        camera_from_dict(bad)


def test_rank_deficient_fits_are_refused_naming_the_cause() -> None:
    truth = phantom_camera(30.0)
    two = plate_points([0.0, -2.0])
    with pytest.raises(CalibrationError, match=r"z_order = 2 needs at least 3 distinct Z levels"):
        RationalCamera.fit(two, truth.project(two), truth.image_shape, z_order=2)
    line = np.stack([np.linspace(-10, 10, 60), np.zeros(60), np.zeros(60)], axis=1)
    with pytest.raises(CalibrationError, match=r"determine only .* of a rational camera"):
        RationalCamera.fit(line, truth.project(line), truth.image_shape)
    # an exact pinhole is P/W = (P Q)/(W Q) for any linear Q: the quadratic denominator is not determined
    with pytest.raises(CalibrationError, match=r"determine only .* linear \(DLT\) system"):
        RationalCamera.fit(two, truth.project(two), truth.image_shape, denominator_order=2)
    with pytest.raises(CalibrationError, match=r"has 16 coefficients per image axis but only 15 points"):
        few = two[:15]
        RationalCamera.fit(few, truth.project(few), truth.image_shape)
    with pytest.raises(CalibrationError, match="denominator_order = 3 is outside the allowed range 1..2"):
        RationalCamera.fit(two, truth.project(two), truth.image_shape, order=2, denominator_order=3)


def test_a_pole_between_the_calibration_points_is_refused() -> None:
    """Data whose true denominator changes sign between the plate positions."""
    world = plate_points([-10.0, -4.0, 4.0, 10.0], half_mm=10.0, n=8)
    w = 1.0 + 0.2 * world[:, 2]  # zero at Z = -5 mm, between the first two levels
    uv = np.stack([100.0 + 5.0 * world[:, 0] / w, 80.0 + 5.0 * world[:, 1] / w], axis=1)
    with pytest.raises(CalibrationError, match="a pole inside the calibrated region"):
        RationalCamera.fit(world, uv, (200, 300), denominator_order=1)


def test_model_limit_through_the_glass_at_70_degrees() -> None:
    """Fitted to the exact refracted projection of the volume: the rational model follows the glass."""
    cam = rig_camera(70.0, pixel_pitch_mm=0.04, image_shape=(200, 320))
    pts = volume_points(*RECONSTRUCTION_VOLUME_MM, 7)
    pts = pts[cam.enclosure.radius_of(pts) < cam.enclosure.inner_radius_mm - 2.0]
    uv = cam.project(pts)
    ok = np.all(np.isfinite(uv), axis=1)
    fit = RationalCamera.fit(pts[ok], uv[ok], cam.image_shape)
    assert volume_accuracy(fit, cam).rms_px < 0.01  # the polynomial: 0.18 px
    # no pole where the flame can be (the projector drops voxels with a denominator <= 0) ...
    assert fit.lowest_denominator_between(accuracy_points(cam)[0]) > 0.05
    # ... though beyond the glass the denominator follows the grazing refraction through zero
    assert fit.lowest_denominator(*zip(*RECONSTRUCTION_VOLUME_MM, strict=True)) < 0.0


@pytest.mark.integration  # compiles the projector kernels
def test_projector_is_adjoint_with_rational_cameras() -> None:
    grid = Grid((-4, 4), (-4, 4), (-4, 4), voxels_per_mm=4)
    cams = []
    for theta in (-50.0, 0.0, 50.0):
        truth = phantom_camera(theta)
        world = plate_points([-6.0, -8.0, 0.0, -2.0, 6.0, 4.0], half_mm=6.0)
        cams.append(RationalCamera.fit(world, distorted(world, truth), truth.image_shape))
    projector = Projector(cams, grid)
    rng = np.random.default_rng(1)
    x = rng.random(grid.shape, dtype=np.float32)
    y = [rng.random(tuple(shape), dtype=np.float32) for shape in projector.shapes]
    ax = projector.forward(x)
    lhs = sum(float(np.dot(a.ravel().astype(np.float64), b.ravel())) for a, b in zip(ax, y, strict=True))
    rhs = float(np.dot(x.ravel().astype(np.float64), projector.back(y).ravel()))
    assert abs(lhs - rhs) < 1e-5 * abs(lhs)
    assert all(np.sum(image) > 0 for image in projector.forward(np.ones(grid.shape, dtype=np.float32)))
