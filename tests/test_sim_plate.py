"""The calibration-plate renderer: geometry of the dots, coverage, blur, lighting, occlusion."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from _calib_setup import phantom_camera

from reconstruction.calibration.plate import BACK, FRONT, PLATES, DualPlanePlate, PlatePlacement
from reconstruction.cameras.pinhole import PinholeCamera
from sim.plate import defocus_sigma, plate_coverage, render_plate, uneven_illumination


def test_design_plate_geometry() -> None:
    plate = PLATES["design-dual-plane"]
    dots = plate.dots()
    front, back = dots.plane == FRONT, dots.plane == BACK
    assert (front.sum(), back.sum()) == (121, 100)
    assert np.allclose(dots.world_mm[front, 2], 0.0) and np.allclose(dots.world_mm[back, 2], -2.0)
    assert np.allclose(dots.world_mm[front, :2].min(axis=0), -50) and np.allclose(
        dots.world_mm[back, :2].max(axis=0), 45
    )
    origin = (dots.diameter_mm > plate.dot_diameter_mm).nonzero()[0]
    assert len(origin) == 1 and np.allclose(dots.world_mm[origin[0]], 0.0)
    turned = plate.dots(PlatePlacement((0.0, 25.0, 0.0), yaw_deg=90.0))
    assert np.allclose(turned.world_mm[back][0], [-2.0, 25 - 45.0, 45.0])  # back plane now at X = -2


def isolated_dot_plate() -> DualPlanePlate:
    return DualPlanePlate(
        front_shape=(3, 3),
        back_shape=(0, 0),
        pitch_mm=2.37,
        dot_diameter_mm=0.7,
        origin_marker_diameter_mm=None,
    )


def test_dot_intensity_centroid_is_the_projected_centre_and_area_is_right() -> None:
    cam = PinholeCamera.look_at(
        (0.0, 0.0, 1000.0),
        (0.0, 0.0, 0.0),
        focal_length_mm=30.0,
        pixel_pitch_mm=0.0025,
        image_shape=(200, 200),
        principal_point_px=(100.37, 99.71),
    )
    plate = isolated_dot_plate()
    coverage = plate_coverage(cam, plate, supersample=4)
    v, u = np.mgrid[0:200, 0:200]
    for centre in cam.project(plate.dots().world_mm):
        window = np.hypot(u - centre[0], v - centre[1]) < 9
        w = np.where(window, coverage, 0.0)
        assert np.allclose([(w * u).sum() / w.sum(), (w * v).sum() / w.sum()], centre, atol=1e-6)
        assert w.sum() == pytest.approx(np.pi * (0.35 * 12) ** 2, rel=0.01)


def test_a_window_of_the_image_sees_what_the_whole_image_sees_there() -> None:
    """Dots off a small image are not sampled; those straddling its edge still are, in full."""
    plate = PLATES["design-dual-plane"]

    def camera(shape: tuple[int, int], principal_point_px: tuple[float, float]) -> PinholeCamera:
        return PinholeCamera.look_at((0.0, 0.0, 1000.0), (0.0, 0.0, 0.0), focal_length_mm=30.0,
                                     pixel_pitch_mm=0.0025, image_shape=shape,
                                     principal_point_px=principal_point_px)  # fmt: skip

    whole = plate_coverage(camera((1000, 1000), (499.5, 499.5)), plate, supersample=2)
    r0, c0 = 397, 433  # a 96 x 80 px window cutting through dots on every side
    window = plate_coverage(camera((96, 80), (499.5 - c0, 499.5 - r0)), plate, supersample=2)
    crop = whole[r0 : r0 + 96, c0 : c0 + 80]
    edges = np.concatenate([window[0], window[-1], window[:, 0], window[:, -1]])
    assert edges.max() > 0.5  # dots straddle the window's edges
    np.testing.assert_allclose(window, crop, atol=1e-12)


def test_blur_lighting_noise_and_occlusion() -> None:
    cam = phantom_camera(0.0)
    plate = isolated_dot_plate()
    sharp = render_plate(cam, plate)
    assert sharp.min() == 20.0 and np.isclose(sharp.max(), 200.0)
    blurred = render_plate(cam, plate, blur_sigma_px=2.0)
    assert blurred.max() < 190 and np.isclose((blurred - 20).sum(), (sharp - 20).sum(), rtol=1e-6)
    per_dot = render_plate(cam, plate, blur_sigma_px=defocus_sigma((0, 0, 1000), 1000.0, 0.5))
    assert np.allclose(per_dot, sharp)  # every dot in the focal plane
    light = uneven_illumination(cam.image_shape, gradient=0.5, angle_deg=0.0, vignetting=0.0)
    lit = render_plate(cam, plate, illumination=light)
    assert np.isclose(light[:, -1].mean() / light[:, 0].mean(), 1.25 / 0.75, rtol=0.02)
    assert np.allclose(lit, sharp * light)
    noisy = render_plate(cam, plate, noise_std=3.0, rng=np.random.default_rng(0))
    assert 2.8 < np.std(noisy - sharp) < 3.2
    hidden = render_plate(cam, plate, occlude_px=[(0, 400, 0, 200)])
    assert np.all(hidden[:, :200] == 20.0) and np.array_equal(hidden[:, 200:], sharp[:, 200:])
    dark = render_plate(cam, DualPlanePlate(**{**plate.to_dict(), "dots_bright": False}))
    assert dark.max() == 200.0 and np.isclose(dark.min(), 20.0)


def test_renderer_does_not_use_the_detector() -> None:
    tree = ast.parse(Path("sim/plate.py").read_text())
    modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    modules |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any(
        m.startswith("reconstruction.calibration") and m != "reconstruction.calibration.plate"
        for m in modules
    )
    assert "cv2" not in modules
