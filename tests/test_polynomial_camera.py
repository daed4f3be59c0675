"""The Soloff polynomial camera: fit, Z-degree rule, robust weights, rational form."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_setup import PHANTOM_VOLUME_POINTS, phantom_camera

from reconstruction.cameras.base import Camera
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.polynomial import PolynomialCamera, monomial_terms


def plate_points(z_levels, half_mm=15.0, n=16) -> np.ndarray:
    g = np.linspace(-half_mm, half_mm, n)
    return np.stack(np.meshgrid(g, g, z_levels, indexing="ij"), axis=-1).reshape(-1, 3)


def test_terms_follow_soloff() -> None:
    assert len(monomial_terms(3, 1)) == 16  # 10 cubic XY terms + 6 of degree <= 2 times Z
    assert len(monomial_terms(3, 2)) == 19  # Soloff et al. 1997
    assert all(a + b + c <= 3 and c <= 1 for a, b, c in monomial_terms(3, 1))


def test_fit_to_pinhole_points_is_a_camera_and_accurate_near_the_plate() -> None:
    truth = phantom_camera(40.0)
    world = plate_points([0.0, -2.0])
    cam = PolynomialCamera.fit(world, truth.project(world), truth.image_shape)
    assert isinstance(cam, Camera)
    assert cam.z_order == 1  # two Z levels: linear in Z
    assert cam.fit_report.rms_px < 1e-3 and cam.fit_report.n_outliers == 0
    inside = plate_points([-1.0], half_mm=10.0, n=7)
    # between the planes only the Z^2 term of the perspective is missed: a few thousandths of a pixel
    assert np.max(np.abs(cam.project(inside) - truth.project(inside))) < 0.01


def test_z_order_grows_with_the_number_of_plate_positions() -> None:
    truth = phantom_camera(60.0)
    two = plate_points([0.0, -2.0])
    three = plate_points([-6.0, 0.0, 6.0])
    six = plate_points([-6.0, -8.0, 0.0, -2.0, 6.0, 4.0])  # a three-position traverse of the dual plate
    fits = [PolynomialCamera.fit(w, truth.project(w), truth.image_shape) for w in (two, three, six)]
    assert [c.z_order for c in fits] == [1, 2, 2]  # the default stops at Soloff's quadratic
    fits[2] = PolynomialCamera.fit(six, truth.project(six), truth.image_shape, z_order=3)  # >= 4 levels
    err = [
        np.sqrt(
            np.mean(np.sum((c.project(PHANTOM_VOLUME_POINTS) - truth.project(PHANTOM_VOLUME_POINTS)) ** 2, 1))
        )
        for c in fits
    ]
    # a linear Z model cannot follow the perspective's Z^2 term at the volume's +-6 mm faces; the cubic
    # follows its Z^3 term too
    assert err[2] < err[1] < 0.01 < err[0] < 0.2


def test_cubic_z_needs_four_levels() -> None:
    truth = phantom_camera(30.0)
    three = plate_points([-6.0, 0.0, 6.0])
    with pytest.raises(CalibrationError, match=r"z_order = 3 needs at least 4 distinct Z levels.*have 3"):
        PolynomialCamera.fit(three, truth.project(three), truth.image_shape, z_order=3)
    with pytest.raises(CalibrationError, match=r"z_order = 4 is outside the allowed range 0..3"):
        four = plate_points([-6.0, -2.0, 2.0, 6.0, 8.0])
        PolynomialCamera.fit(four, truth.project(four), truth.image_shape, order=5, z_order=4)


def test_quadratic_z_on_two_levels_is_refused_naming_the_cause() -> None:
    truth = phantom_camera(0.0)
    world = plate_points([0.0, -2.0])
    with pytest.raises(
        CalibrationError, match=r"z_order = 2 needs at least 3 distinct Z levels.*have 2 \(Z = -2, 0"
    ):
        PolynomialCamera.fit(world, truth.project(world), truth.image_shape, z_order=2)


def test_rank_deficient_points_are_refused() -> None:
    truth = phantom_camera(0.0)
    line = np.stack([np.linspace(-10, 10, 40), np.zeros(40), np.repeat([0.0, -2.0], 20)], axis=1)
    with pytest.raises(CalibrationError, match=r"determine only 4 of the 10 coefficients .* \(z_order 0\)"):
        PolynomialCamera.fit(line, truth.project(line), truth.image_shape)
    few = plate_points([0.0, -2.0], n=2)
    with pytest.raises(CalibrationError, match="16 coefficients per image axis but only 8 points"):
        PolynomialCamera.fit(few, truth.project(few), truth.image_shape)
    with pytest.raises(CalibrationError, match="order = 6 is outside the allowed range 1..5"):
        PolynomialCamera.fit(few, truth.project(few), truth.image_shape, order=6)


def test_higher_orders_fit_but_have_no_rational_form() -> None:
    truth = phantom_camera(20.0)
    world = plate_points([0.0, -2.0])
    cam = PolynomialCamera.fit(world, truth.project(world), truth.image_shape, order=5)
    assert cam.fit_report.rms_px < 1e-3 and len(cam.terms) == 21 + 15
    with pytest.raises(ValueError, match="order 5 has no RationalMap"):
        cam.as_rational()


def test_robust_fit_ignores_outliers() -> None:
    rng = np.random.default_rng(3)
    truth = phantom_camera(-30.0)
    world = plate_points([0.0, -2.0])
    image = truth.project(world) + rng.normal(0.0, 0.02, (world.shape[0], 2))
    bad = rng.choice(world.shape[0], 25, replace=False)  # 5 % of the dots mis-detected by 2-6 px
    image[bad] += rng.uniform(2.0, 6.0, (25, 2)) * rng.choice([-1, 1], (25, 2))
    cam = PolynomialCamera.fit(world, image, truth.image_shape)
    assert set(np.flatnonzero(cam.fit_report.weights == 0)) == set(bad)
    assert cam.fit_report.rms_px < 0.03 and cam.fit_report.n_outliers == 25
    near = plate_points([-1.0], half_mm=12.0, n=9)
    robust_err = np.max(np.linalg.norm(cam.project(near) - truth.project(near), axis=1))
    plain = np.linalg.lstsq(  # the same model by ordinary least squares, for comparison
        np.stack(
            [np.prod(((world - cam.world_centre_mm) / cam.world_scale_mm) ** t, axis=1) for t in cam.terms], 1
        ),
        (image - cam.image_centre_px) / cam.image_scale_px,
        rcond=None,
    )[0]
    ols = PolynomialCamera(
        image_shape=truth.image_shape,
        order=3,
        z_order=1,
        coeffs=plain,
        world_centre_mm=cam.world_centre_mm,
        world_scale_mm=cam.world_scale_mm,
    )
    ols_err = np.max(np.linalg.norm(ols.project(near) - truth.project(near), axis=1))
    assert robust_err < 0.03 and ols_err > 3 * robust_err


@pytest.mark.parametrize("theta_deg", [-60.0, 0.0, 45.0])
def test_as_rational_agrees_with_project(theta_deg: float) -> None:
    truth = phantom_camera(theta_deg)
    world = plate_points([-5.0, -3.0, 1.0, 3.0]) + [3.0, 20.0, -40.0]  # off-centre: expansion is not trivial
    cam = PolynomialCamera.fit(world, truth.project(world), truth.image_shape)
    rational = cam.as_rational()
    assert np.all(rational.cw[1:] == 0) and rational.cw[0, 0, 0] == 1.0
    pts = np.random.default_rng(0).uniform(-25, 25, (2000, 3)) + [3.0, 20.0, -40.0]
    assert np.max(np.abs(rational.evaluate(pts) - cam.project(pts))) < 1e-6
