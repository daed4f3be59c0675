"""Self-calibration: corrected cameras, disparity maps, gauge, and the loop on simulated views."""

from __future__ import annotations

import json
from functools import cache

import h5py
import numpy as np
import pytest
import scipy.ndimage

from reconstruction import ConicalSheetPhantom, Grid, PinholeCamera, Projector, quality, reconstruct
from reconstruction.cameras.io import camera_from_json, read_camera_h5, write_camera_h5
from reconstruction.errors import ReconstructionError
from reconstruction.self_calibration import io
from reconstruction.self_calibration.correction import CorrectedCamera, ImageCorrection
from reconstruction.self_calibration.disparity import DisparitySettings, measure_disparity
from reconstruction.self_calibration.gauge import common_motion, projection_jacobians
from reconstruction.self_calibration.registration import register_warp
from reconstruction.self_calibration.self_calibrate import SelfCalibrationSettings, self_calibrate
from sim.render import render
from tests.recon_setup import arc_cameras

# The tests' set-up: the half-scale reference phantom seen by 9 views over 120 degrees at 9 px/mm
# (150 x 150 px), judged on its own 6 voxels/mm grid (voxels of 1.5 px, as the docs' 8 voxels/mm at
# 12 px/mm, 2.4 times fewer of them). docs/self-calibration.md "Tests" has its numbers.
GRID = Grid(x_mm=(-3, 3), y_mm=(-3.5, 3.5), z_mm=(-3, 3), voxels_per_mm=6)
SHAPE = (150, 150)
DISTANCE_MM = 4000.0 / 3.0  # f = 30 mm, 2.5 um pixels: 9 px/mm at the axis
PROBE = np.array([[0.0, 0.0, 0.0], [1.5, 2.0, -1.0], [-2.0, -2.5, 1.5]])


# a smooth distortion of up to 2 px over the flame in three views (normalised pixel coordinates, 75 px)
DISTORTIONS = {
    1: [[0.5, -0.3], [3.0, 0.5], [-1.0, 2.5]],
    4: [[-0.8, 0.4], [-2.0, 1.0], [1.5, -2.0]],
    7: [[1.0, 0.6], [1.0, -2.5], [2.0, 1.5]],
}
SHIFT_PX = 2.0  # of the last view (the one MART processes last), along u


@cache
def setup():
    truth = ConicalSheetPhantom().scaled(0.5).sample(GRID)
    cams = arc_cameras(9, 120.0, DISTANCE_MM, image_shape=SHAPE)
    return truth, cams, render(truth, GRID, cams)


def mart_quality(images, cams, truth):
    return quality(reconstruct(images, cams, GRID, progress=False), truth)


@cache
def perfect_quality():
    truth, cams, images = setup()
    return mart_quality(images, cams, truth)


@cache
def flame_points():
    truth, _, _ = setup()
    idx = np.argwhere(truth > 0.2 * truth.max())[::20]
    return np.asarray(GRID.origin_mm) + (idx + 0.5) * GRID.spacing_mm


def camera_error_px(cam, truth_cam, points=PROBE):
    return float(np.linalg.norm(cam.project(points) - truth_cam.project(points), axis=1).max())


def shifted_cameras():
    _, cams, _ = setup()
    return cams[:-1] + [CorrectedCamera(cams[-1], ImageCorrection.shift(SHAPE, SHIFT_PX, 0.0))]


def distorted_cameras():
    _, cams, _ = setup()
    centre = (SHAPE[1] / 2 - 0.5, SHAPE[0] / 2 - 0.5)
    return [
        CorrectedCamera(cam, ImageCorrection(1, np.array(DISTORTIONS[k]), centre, SHAPE[0] / 2))
        if k in DISTORTIONS
        else cam
        for k, cam in enumerate(cams)
    ]


# one self-calibration (default settings) per kind of error, asserted by several tests
@pytest.fixture(scope="module")
def shifted():
    _, _, images = setup()
    return self_calibrate(images, shifted_cameras(), GRID)


@pytest.fixture(scope="module")
def distorted():
    _, _, images = setup()
    return self_calibrate(images, distorted_cameras(), GRID)


@pytest.fixture(scope="module")
def error_free():
    _, cams, images = setup()
    return self_calibrate(images, cams, GRID)


def test_affine_correction_composes_exactly_into_the_rational_map():
    cam = arc_cameras(3)[2]
    corr = ImageCorrection(1, np.array([[1.5, -0.7], [0.4, -0.2], [0.3, 0.6]]), (200.0, 200.0), 200.0)
    corrected = CorrectedCamera(cam, corr)
    pts = np.random.default_rng(0).uniform(-6, 6, (50, 3))
    np.testing.assert_allclose(corrected.as_rational().evaluate(pts), corrected.project(pts), atol=1e-9)
    np.testing.assert_allclose(
        corr.invert(corr.apply(pts[:, :2] * 30 + 200)), pts[:, :2] * 30 + 200, atol=1e-6
    )


def test_quadratic_correction_is_refitted_within_a_small_error():
    cam = arc_cameras(3)[0]
    corr = ImageCorrection(
        2, np.array([[0.5, 0], [0, 0], [0, 0], [1.0, 0.5], [0, -1.0], [0.3, 0]]), (200.0, 200.0), 200.0
    )
    corrected = CorrectedCamera(cam, corr, fit_box_mm=[GRID.x_mm, GRID.y_mm, GRID.z_mm])
    pts = np.random.default_rng(1).uniform(-3, 3, (50, 3))
    assert np.abs(corrected.as_rational().evaluate(pts) - corrected.project(pts)).max() < 0.01
    assert corrected.rational_error_px < 0.01


def test_corrected_camera_round_trips_through_json_and_hdf5(tmp_path):
    cam = CorrectedCamera(
        arc_cameras(3)[1], ImageCorrection.shift((400, 400), 1.25, -0.5), record={"disparity_before_px": 1.3}
    )
    again = camera_from_json(json.dumps(cam.to_dict()))
    np.testing.assert_allclose(again.project(PROBE), cam.project(PROBE))
    with h5py.File(tmp_path / "c.h5", "w") as f:
        write_camera_h5(f.create_group("camera"), cam)
    with h5py.File(tmp_path / "c.h5", "r") as f:
        loaded = read_camera_h5(f["camera"])
    np.testing.assert_allclose(loaded.project(PROBE), cam.project(PROBE))
    assert loaded.record["disparity_before_px"] == 1.3


@pytest.mark.parametrize("shift", [(2.7, -1.3), (-0.4, 0.25)])
def test_disparity_of_a_shifted_image(shift):
    rng = np.random.default_rng(2)
    pattern = np.clip(scipy.ndimage.gaussian_filter(rng.random((160, 160)), 3) - 0.5, 0, None)
    moved = scipy.ndimage.shift(pattern, (shift[1], shift[0]), order=3)
    whole = measure_disparity(moved, pattern)
    np.testing.assert_allclose(whole.disparity_px[0], shift, atol=0.01)
    windows = measure_disparity(moved, pattern, DisparitySettings(window_px=32, step_px=16))
    assert windows.n_windows > 20
    np.testing.assert_allclose(np.median(windows.disparity_px, axis=0), shift, atol=0.05)


def test_registration_recovers_an_affine_warp_with_gain_and_offset():
    rng = np.random.default_rng(4)
    pattern = np.clip(scipy.ndimage.gaussian_filter(rng.random((120, 120)), 3) - 0.5, 0, None)
    warp = ImageCorrection(1, np.array([[1.3, -0.6], [1.5, 0.4], [-0.8, 1.1]]), (59.5, 59.5), 60.0)
    vv, uu = np.mgrid[0:120, 0:120].astype(float)
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    source = warp.invert(uv)  # recorded(x) = pattern(x - d): the pixel x shows the pattern at x - d
    recorded = scipy.ndimage.map_coordinates(pattern, [source[:, 1], source[:, 0]], order=3).reshape(120, 120)
    fit = register_warp(2.0 * recorded + 0.1, pattern, order=1)
    # the fit is at the recorded position x: d(x) = c(x - d(x)) for the camera correction c
    x = uv[::37]
    d = fit.warp.displacement(x)
    np.testing.assert_allclose(d, warp.displacement(x - d), atol=0.01)
    assert fit.gain == pytest.approx(2.0, rel=0.02) and fit.correlation > 0.99


def test_gauge_removes_a_common_translation_but_not_one_view_error():
    cams = arc_cameras(7)
    pts = np.random.default_rng(3).uniform(-3, 3, (200, 3))
    jac = [projection_jacobians(c, pts) for c in cams]
    motion = np.array([0.02, -0.03, 0.01])  # mm: every view sees the same world translation
    disp = [j @ motion for j in jac]
    disp[3] = disp[3] + np.array([1.0, 0.0])  # plus a real error of view 3
    gauge, params, weights = common_motion(disp, jac, pts, np.ones(len(pts)), motion="translation")
    np.testing.assert_allclose(params, motion, atol=1e-6)
    assert weights[3] == 0.0
    np.testing.assert_allclose(disp[3] - gauge[3], np.broadcast_to([1.0, 0.0], (200, 2)), atol=1e-6)


def test_the_injected_errors_cost_quality():
    truth, cams, images = setup()
    points = flame_points()
    assert camera_error_px(shifted_cameras()[-1], cams[-1], points) == pytest.approx(SHIFT_PX)
    assert mart_quality(images, shifted_cameras(), truth) < perfect_quality() - 0.05
    distorted = distorted_cameras()
    assert all(1.7 < camera_error_px(distorted[k], cams[k], points) < 2.1 for k in DISTORTIONS)
    assert mart_quality(images, distorted, truth) < perfect_quality() - 0.015


def test_a_shifted_last_view_is_found_and_corrected(shifted):
    _, cams, _ = setup()
    assert shifted.history[0][-1] > 1.8  # the leave-one-out judge sees the whole error
    for cam in shifted.cameras:  # u and v
        assert max(cam.record["disparity_after_uv_px"]) < 0.2
    for cam, truth_cam in zip(shifted.cameras[:-1], cams[:-1], strict=True):  # good views held
        assert camera_error_px(cam, truth_cam) < 0.05
    # corrected from 2 px; what is left reads below the shift stage's tolerance (0.15 px) and is kept
    assert camera_error_px(shifted.cameras[-1], cams[-1]) < 0.2


def test_a_smooth_distortion_of_several_views_is_corrected(distorted):
    _, cams, _ = setup()
    for k, (cam, truth_cam) in enumerate(zip(distorted.cameras, cams, strict=True)):
        assert cam.record["disparity_after_px"] < 0.2
        if k in DISTORTIONS:
            assert camera_error_px(cam, truth_cam, flame_points()) < 0.5  # from 1.7-2.1 px
        else:
            assert camera_error_px(cam, truth_cam, flame_points()) < 0.05


@pytest.mark.parametrize("case", ["shifted", "distorted"])
def test_self_calibration_restores_the_quality_of_perfect_cameras(case, request):
    truth, _, images = setup()
    result = request.getfixturevalue(case)
    assert mart_quality(images, result.cameras, truth) > perfect_quality() - 0.01


def test_error_free_views_keep_their_calibration(error_free):
    _, cams, _ = setup()
    assert error_free.rounds == 0  # all three stages measured, none corrected
    for cam, truth_cam in zip(error_free.cameras, cams, strict=True):  # the last-processed view included
        assert camera_error_px(cam, truth_cam, flame_points()) < 0.05
        assert cam.record["disparity_after_px"] < 0.2


def test_io_round_trip(tmp_path):
    _, cams, images = setup()
    path = io.write_input(tmp_path / io.INPUT_NAME, images, cams, GRID)
    imgs, cameras, grid = io.read_input(path)
    assert grid.shape == GRID.shape and len(cameras) == 9
    np.testing.assert_allclose(imgs[4], images[4], rtol=1e-6)
    assert isinstance(cameras[0], PinholeCamera)
    assert Projector(cameras, grid).n_views == 9


def test_an_intermediate_state_of_smart_is_the_shorter_reconstruction():
    # the joint judge is taken from the bias reconstruction (reconstruct(on_iteration=)): it must be the same
    _, cams, images = setup()
    kept = {}
    longer = reconstruct(
        images,
        cams,
        GRID,
        method="smart",
        iterations=5,
        progress=False,
        on_iteration=lambda done, volume: kept.setdefault(done, volume.copy()),
    )
    assert sorted(kept) == [1, 2, 3, 4, 5]
    np.testing.assert_array_equal(
        kept[3], reconstruct(images, cams, GRID, method="smart", iterations=3, progress=False)
    )
    np.testing.assert_array_equal(kept[5], longer)


def test_mart_is_refused_as_a_judge():
    _, cams, images = setup()
    with pytest.raises(ReconstructionError, match="order-independent"):
        self_calibrate(images, cams, GRID, SelfCalibrationSettings(method="mart"))


@pytest.mark.slow  # 8 s: several rounds of nine leave-one-out reconstructions; (a) covers one shifted view
def test_several_shifted_views_are_corrected_worst_first():
    truth, cams, images = setup()
    bad = list(cams)
    for k, (du, dv) in {2: (1.5, 0.0), 5: (-2.0, 0.0), 8: (1.0, 1.5)}.items():
        bad[k] = CorrectedCamera(cams[k], ImageCorrection.shift(SHAPE, du, dv))
    result = self_calibrate(images, bad, GRID, SelfCalibrationSettings(correction_order=0))
    for cam in result.cameras:
        assert max(cam.record["disparity_after_uv_px"]) < 0.2
    assert mart_quality(images, result.cameras, truth) > perfect_quality() - 0.01


def test_a_joint_smart_judge_points_at_the_shifted_view():
    _, cams, images = setup()
    bad = list(cams)
    bad[3] = CorrectedCamera(cams[3], ImageCorrection.shift(SHAPE, -2.0, 0.0))
    result = self_calibrate(
        images, bad, GRID, SelfCalibrationSettings(correction_order=0, judge="joint", max_rounds=0)
    )
    assert int(np.argmax(result.history[0])) == 3
    assert result.rounds == 0 and all(c.correction.is_identity for c in result.cameras)


def test_cli_self_calibrate_writes_corrected_cameras(tmp_path, capsys):
    from ctc.cli.main import main

    grid = Grid(x_mm=(-3, 3), y_mm=(-3.5, 3.5), z_mm=(-3, 3), voxels_per_mm=4)
    cams = arc_cameras(5, 120.0, image_shape=(200, 200))
    images = render(ConicalSheetPhantom().scaled(0.5).sample(grid), grid, cams)
    io.write_input(tmp_path / io.INPUT_NAME, images, cams, grid)
    assert main(["self-calibrate", str(tmp_path), "--max-rounds", "0"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert len(printed["views"]) == 5 and printed["rounds"] == 0
    with h5py.File(tmp_path / io.RESULT_NAME, "r") as f:
        cam = read_camera_h5(f["views/4/camera"])
        assert json.loads(f.attrs["summary"])["rounds"] == 0
        assert f["views/4/disparity_before/disparity_px"].attrs["units"].startswith("px")
    np.testing.assert_allclose(cam.project(PROBE), cams[4].project(PROBE))


def test_cli_refuses_a_campaign_without_input(tmp_path, capsys):
    from ctc.cli.main import main

    assert main(["self-calibrate", str(tmp_path / "missing")]) == 2
    assert "is not a directory" in capsys.readouterr().err
    assert main(["self-calibrate", str(tmp_path)]) == 2
    assert io.INPUT_NAME in capsys.readouterr().err
