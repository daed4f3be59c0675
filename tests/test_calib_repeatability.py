"""Repositioning precision on simulated plates with a known jitter."""

import numpy as np
import pytest

from reconstruction.calib_diagnostics.inputs import load_images
from reconstruction.calib_diagnostics.repeatability import repeatability
from reconstruction.calibration import PLATES, PlatePlacement, observe_plate
from reconstruction.cameras.errors import CalibrationError
from sim.calib_scenes import repositioning_set, rig_camera

PLATE = PLATES["design-dual-plane"]
NOMINAL = PlatePlacement((0.0, 25.0, 0.0))


@pytest.fixture(scope="module")
def scene():
    camera = rig_camera(0.0, enclosure=False, pixel_pitch_mm=0.04, image_shape=(200, 320))
    rs = repositioning_set(camera, PLATE, 12, nominal=NOMINAL, sigma_mm=0.05, noise_std=6.0, seed=3)
    obs = [
        observe_plate(im, PLATE, pl, view_angle_deg=0.0)
        for im, pl in zip(rs.images, rs.placements, strict=True)
    ]
    return camera, rs, obs


def test_repositioning_sigma_within_10_percent(scene):
    _, rs, obs = scene
    result = repeatability(obs)
    true = rs.offsets_mm().std(axis=0, ddof=1)
    est = result.repositioning_mm
    assert est[0] == pytest.approx(true[0], rel=0.10)
    assert est[1] == pytest.approx(true[1], rel=0.10)
    assert result.dominant == "repositioning"


def test_detector_noise_floor_within_20_percent(scene):
    camera, _, obs = scene
    result = repeatability(obs)
    # truth: detected minus exactly projected centres, each dot's mean (its fixed bias) removed
    errors = [
        dict(zip(o.dots.keys(), o.image_px - camera.project(o.dots.world_mm), strict=True)) for o in obs
    ]
    keys = sorted(set(errors[0]).intersection(*errors[1:]))
    e = np.array([[d[k] for k in keys] for d in errors])
    e -= e.mean(axis=0)
    true_noise = np.sqrt(np.sum(e**2) / ((e.shape[0] - 1) * e.shape[1] * 2))
    assert result.noise_px == pytest.approx(true_noise, rel=0.20)
    assert result.noise_px > 0.005


def test_detection_dominates_without_jitter():
    camera = rig_camera(0.0, enclosure=False, pixel_pitch_mm=0.04, image_shape=(200, 320))
    rs = repositioning_set(camera, PLATE, 5, nominal=NOMINAL, sigma_mm=0.0, noise_std=6.0, seed=4)
    obs = [
        observe_plate(im, PLATE, pl, view_angle_deg=0.0)
        for im, pl in zip(rs.images, rs.placements, strict=True)
    ]
    assert repeatability(obs).dominant == "detection"


def test_too_few_images_and_mixed_sizes_refused(scene, tmp_path):
    _, _, obs = scene
    with pytest.raises(CalibrationError, match="at least 3"):
        repeatability(obs[:2])
    np.save(tmp_path / "a.npy", np.zeros((20, 30)))
    np.save(tmp_path / "b.npy", np.zeros((20, 31)))
    with pytest.raises(CalibrationError, match="mixed sizes"):
        load_images([tmp_path / "a.npy", tmp_path / "b.npy"])
