"""Refraction through the quartz enclosure, thin-lens blur, and the thesis's pinhole-through-glass finding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from foundation.config import default_sim_rig
from reconstruction.cameras.base import Camera
from sim.optics import Enclosure, RefractedCamera, ThinLens, fused_silica_index, hinge_pinhole

ENCLOSURE = Enclosure.from_rig(default_sim_rig())


def test_fused_silica_index_malitson():
    assert fused_silica_index(310) == pytest.approx(1.4851, abs=5e-4)
    assert fused_silica_index(550) == pytest.approx(1.4599, abs=5e-4)
    assert fused_silica_index(587.6) == pytest.approx(1.4585, abs=2e-4)  # the textbook n_d


def test_enclosure_from_config():
    assert (ENCLOSURE.outer_radius_mm, ENCLOSURE.inner_radius_mm, ENCLOSURE.axis_z_mm) == (
        105.0,
        102.0,
        -85.0,
    )


def _hand_trace(alpha_deg: float, n: float):
    """One ray in the XZ plane from the theta = 0 camera, traced with circle geometry and Snell's law."""
    c = np.array([0.0, 600.0])  # (x, z) of the camera centre
    axis = np.array([0.0, -85.0])
    a = math.radians(alpha_deg)
    d = np.array([math.sin(a), -math.cos(a)])

    def circle_hit(p, q, r):  # smallest positive s with |p + s q - axis| = r
        w = p - axis
        b, cc = w @ q, w @ w - r * r
        roots = sorted([-b - math.sqrt(b * b - cc), -b + math.sqrt(b * b - cc)])
        return p + next(s for s in roots if s > 1e-9) * q

    def snell(q, normal, n1, n2):  # normal points back towards the incoming ray
        cos_i = -(q @ normal)
        sin_i = math.sqrt(1 - cos_i**2)
        sin_t = n1 / n2 * sin_i
        tangent = (q + cos_i * normal) / sin_i
        return -math.sqrt(1 - sin_t**2) * normal + sin_t * tangent

    h1 = circle_hit(c, d, 105.0)
    d1 = snell(d, (h1 - axis) / 105.0, 1.0, n)
    h2 = circle_hit(h1, d1, 102.0)
    d2 = snell(d1, (h2 - axis) / 102.0, n, 1.0)
    end = h2 + 80.0 * d2
    as3 = lambda v, y: np.array([v[0], y, v[1]])  # noqa: E731
    return as3(d, 0.0), as3(end, 25.0), as3(d1, 0.0), as3(d2, 0.0)


def test_refraction_matches_a_hand_traced_ray():
    base = hinge_pinhole(0.0)
    camera = RefractedCamera(base, ENCLOSURE, 310.0)
    n = fused_silica_index(310.0)
    d, point, d1, d2 = _hand_trace(3.0, n)
    # Snell by hand bends the ray towards the normal in the glass and back out again
    assert not np.allclose(d1, d) and np.allclose(d2, d2 / np.linalg.norm(d2))
    found = camera.ray_directions(point[None, :])[0]
    np.testing.assert_allclose(found, d, atol=1e-9)
    np.testing.assert_allclose(
        camera.project(point[None, :]), base.project((base.centre_mm + 50 * d)[None, :])
    )
    # and the straight line of sight is off by the lateral shift of the glass (a visible fraction of a pixel)
    assert np.linalg.norm(camera.project(point[None, :]) - base.project(point[None, :])) > 0.1


def test_shift_small_at_the_centre_larger_at_wide_angles():
    near_centre = np.array(
        [[x, 25.0 + y, z] for x in (-3, 0, 3) for y in (-3, 0, 3) for z in (-3, 0, 3)], float
    )

    def shift(theta):
        base = hinge_pinhole(theta)
        uv = RefractedCamera(base, ENCLOSURE, 310.0).project(near_centre)
        return np.linalg.norm(uv - base.project(near_centre), axis=1)

    s0, s70 = shift(0.0), shift(70.0)
    assert s0.max() < 0.6  # px: at normal incidence the wall barely moves the centre
    assert s0[13] < 1e-6  # the point on the optical axis is not moved at all
    assert s70.min() > 3.0 and s70.mean() > 5 * s0.mean()


def _plate_points() -> np.ndarray:
    """The dual-plane plate (10 mm dots, planes 2 mm apart) facing theta = 0, in the 50 mm window."""
    x, y = np.meshgrid(np.arange(-50.0, 51.0, 10.0), np.arange(0.0, 51.0, 10.0))
    planes = [np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=1) for z in (0.0, -2.0)]
    return np.vstack(planes)


def _dlt_residual_px(points: np.ndarray, uv: np.ndarray) -> float:
    """Mean reprojection error of a pinhole (DLT, P[2,3] = 1) fitted by linear least squares."""
    n = len(points)
    a = np.zeros((2 * n, 11))
    b = uv.reshape(-1)
    a[0::2, 0:3], a[0::2, 3] = points, 1.0
    a[1::2, 4:7], a[1::2, 7] = points, 1.0
    a[0::2, 8:] = -uv[:, :1] * points
    a[1::2, 8:] = -uv[:, 1:] * points
    m = np.append(np.linalg.lstsq(a, b, rcond=None)[0], 1.0).reshape(3, 4)
    h = points @ m[:, :3].T + m[:, 3]
    return float(np.linalg.norm(h[:, :2] / h[:, 2:] - uv, axis=1).mean())


def test_pinhole_fit_through_glass_is_worse_at_wide_angles():
    points = _plate_points()

    def residual(theta):
        camera = RefractedCamera(hinge_pinhole(theta), ENCLOSURE, 310.0)
        uv = camera.project(points)
        rows, cols = camera.image_shape
        seen = (uv[:, 0] >= 0) & (uv[:, 0] < cols) & (uv[:, 1] >= 0) & (uv[:, 1] < rows)
        assert seen.sum() >= 40
        return _dlt_residual_px(points[seen], uv[seen])

    at_0 = residual(0.0)
    for theta in (50.0, 60.0, 70.0, -70.0):
        assert residual(theta) >= 3.0 * at_0, theta
    # without glass a pinhole fits a pinhole exactly
    plain = hinge_pinhole(70.0)
    assert _dlt_residual_px(points, plain.project(points)) < 1e-6


def test_visible_calibration_sees_slightly_different_refraction():
    points = _plate_points()[:20]
    base = hinge_pinhole(70.0)
    uv_uv = RefractedCamera(base, ENCLOSURE, 310.0).project(points)
    uv_vis = RefractedCamera(base, ENCLOSURE, 550.0).project(points)
    difference = np.linalg.norm(uv_uv - uv_vis, axis=1)
    assert 0.01 < difference.mean() < 1.0


def test_points_outside_the_glass_and_no_glass():
    base = hinge_pinhole(30.0)
    outside = np.array([[0.0, 25.0, 150.0], [300.0, 10.0, 200.0]])
    np.testing.assert_allclose(RefractedCamera(base, ENCLOSURE).project(outside), base.project(outside))
    inside = _plate_points()
    np.testing.assert_allclose(RefractedCamera(base, None).project(inside), base.project(inside))


def test_thin_lens_blur_from_the_lens_equation():
    lens = ThinLens(100.0, 2.8, 600.0)
    v_focus = 1 / (1 / 100 - 1 / 600)
    v_far = 1 / (1 / 100 - 1 / 620)
    assert lens.blur_diameter_mm(620.0) == pytest.approx(100 / 2.8 * (v_focus - v_far) / v_far)
    camera = RefractedCamera(hinge_pinhole(0.0), ENCLOSURE, 310.0, lens=lens)
    assert camera.lens.focus_distance_mm == pytest.approx(599.0, abs=0.1)  # 3 mm of glass at n = 1.485
    blur = camera.blur_diameter_px(np.array([[0.0, 25.0, 0.0], [0.0, 25.0, -20.0], [10.0, 25.0, 10.0]]))
    assert blur[0] < 1e-6  # focused on the burner axis, through the glass
    # 20 mm behind focus: 0.23 mm on the sensor, 11.6 px of 20 um; i.e. 0.058 mm per mm at the object
    # (magnification 0.2), the design's "0.06 mm per mm" rule of thumb
    assert blur[1] == pytest.approx(11.6, abs=0.2)
    assert blur[1] * 0.020 / 0.2 / 20.0 == pytest.approx(0.058, abs=0.003)
    # at 70 degrees the near edge of the plate is far out of focus: why outer calibrations failed
    wide = RefractedCamera(hinge_pinhole(70.0), ENCLOSURE, 310.0, lens=lens)
    edge_blur = wide.blur_diameter_px(np.array([[50.0, 25.0, 0.0], [-50.0, 25.0, 0.0]]))
    assert edge_blur.min() > 25.0


def test_camera_like_object():
    camera = RefractedCamera(hinge_pinhole(10.0), ENCLOSURE, 310.0)
    assert camera.image_shape == (400, 640)
    assert isinstance(camera, Camera)
    with pytest.raises(NotImplementedError, match="no exact rational form"):
        camera.as_rational()
    assert camera.to_dict()["enclosure"]["outer_radius_mm"] == 105.0


def test_tabulated_camera_matches_the_exact_projection():
    exact = RefractedCamera(hinge_pinhole(70.0), ENCLOSURE, 310.0)
    lower, upper = (-20.0, 20.0, 5.0), (20.0, 30.0, 20.0)  # reaches the glass (z = 17 mm at x = 0)
    fast = exact.tabulated(lower, upper, step_mm=1.0)
    points = np.random.default_rng(3).uniform(lower, upper, size=(400, 3))
    assert np.max(np.linalg.norm(fast.project(points) - exact.project(points), axis=1)) < 0.05
    assert np.max(np.abs(fast.blur_diameter_px(points) - exact.blur_diameter_px(points))) < 0.3
    outside = np.array([[0.0, 80.0, 0.0]])
    np.testing.assert_allclose(fast.project(outside), exact.project(outside))
    assert fast.image_shape == (400, 640)
