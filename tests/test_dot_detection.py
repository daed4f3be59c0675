"""Dot detection on rendered plates: noisy, unevenly lit, blurred; sub-pixel refinement beats OpenCV."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_setup import phantom_camera
from scipy.spatial import cKDTree

from analysis.dots import DotImageError, detect_dots
from reconstruction.calibration import PLATES, DualPlanePlate
from sim.plate import defocus_sigma, render_plate, uneven_illumination


def errors_against_truth(dots, truth_px):
    """Refined and OpenCV centre errors (px) of the detected dots matched to the true projections."""
    dist, _ = cKDTree(truth_px).query(dots.centres_px)
    blob, _ = cKDTree(truth_px).query(dots.blob_centres_px)
    return dist, blob


@pytest.mark.parametrize("theta_deg", [0.0, 50.0])
def test_noisy_uneven_blurred_plate(theta_deg: float) -> None:
    cam, plate = phantom_camera(theta_deg), PLATES["phantom-fine"]
    image = render_plate(
        cam,
        plate,
        blur_sigma_px=1.2,
        noise_std=4.0,
        rng=np.random.default_rng(1),
        illumination=uneven_illumination(cam.image_shape, gradient=0.8, vignetting=0.4),
    )
    dots = detect_dots(image)
    truth = cam.project(plate.dots().world_mm)
    inside = np.all((truth > 15) & (truth < 385), axis=1)  # dots whose centroid window fits
    dist, blob = errors_against_truth(dots, truth)
    assert np.all(dist < 0.3)  # no false detections
    assert len(dots) >= 0.98 * inside.sum()
    rms, blob_rms = np.sqrt(np.mean(dist**2)), np.sqrt(np.mean(blob**2))
    assert rms < 0.04 and rms < 0.7 * blob_rms


def test_refinement_removes_the_blob_centre_bias_under_a_lighting_gradient() -> None:
    """A steep lighting gradient across small foreshortened dots: OpenCV's binarised-contour centres
    are quantised and pulled; the flat-fielded intensity centroid is not."""
    cam, plate = phantom_camera(30.0), PLATES["phantom-fine"]
    light = uneven_illumination(cam.image_shape, gradient=1.5, angle_deg=0.0, vignetting=0.0)
    dots = detect_dots(render_plate(cam, plate, blur_sigma_px=0.7, illumination=light))
    dist, blob = errors_against_truth(dots, cam.project(plate.dots().world_mm))
    assert np.mean(blob) > 3 * np.mean(dist) and np.max(dist) < 0.05


def test_dark_dots_on_a_bright_plate_and_depth_dependent_blur() -> None:
    cam = phantom_camera(60.0)
    plate = DualPlanePlate(**{**PLATES["phantom-fine"].to_dict(), "dots_bright": False})
    blur = defocus_sigma(cam.centre_mm, 1000.0, sigma_per_mm_px=0.08, sigma_in_focus_px=0.5)
    image = render_plate(cam, plate, blur_sigma_px=blur, noise_std=2.0, rng=np.random.default_rng(2))
    dots = detect_dots(image, dots_bright=False)
    dist, _ = errors_against_truth(dots, cam.project(plate.dots().world_mm))
    assert len(dots) > 500 and np.sqrt(np.mean(dist**2)) < 0.03


def test_unusable_images_are_refused() -> None:
    with pytest.raises(
        DotImageError, match="view 'theta=10': the calibration image contains NaN or infinite"
    ):
        detect_dots(np.full((50, 50), np.nan), view="theta=10")
    with pytest.raises(DotImageError, match="must be 2D"):
        detect_dots(np.zeros((3, 50, 50)))
    assert len(detect_dots(np.random.default_rng(0).normal(20, 2, (100, 100)))) == 0
