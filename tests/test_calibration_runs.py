"""Calibrating from run files: the mean of a calibration run's frames and its view angle."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_setup import experiment_camera

from foundation.runfile import RunWriter
from reconstruction.calibration import (
    PLATES,
    CalibrationError,
    PlatePlacement,
    calibrate_run,
    mean_calibration_image,
    reprojection_error,
    volume_points,
)
from sim.plate import render_plate

PLACEMENT = PlatePlacement((0.0, 25.0, 0.0))


def write_run(path, kind="calibration", frames=8, angle=-30.0):
    truth = experiment_camera(angle)
    clean = render_plate(truth, PLATES["design-dual-plane"], PLACEMENT, blur_sigma_px=1.0, supersample=3)
    rng = np.random.default_rng(0)
    with RunWriter(path, kind, view_angle_deg=angle) as run:
        run.create_frames(*truth.image_shape, bit_depth=12)
        if frames:
            noisy = np.clip(np.rint(clean[None] * 10 + rng.normal(0, 30, (frames, *clean.shape))), 0, 4095)
            run.append_frames(noisy.astype(np.uint16))
    return truth


def test_calibrate_from_a_run_file(tmp_path) -> None:
    truth = write_run(tmp_path / "calibration.h5")
    mean = mean_calibration_image(tmp_path / "calibration.h5")
    assert mean.n_frames == 8 and mean.view_angle_deg == -30.0 and mean.view == "theta=-30"
    cal = calibrate_run(tmp_path / "calibration.h5", PLATES["design-dual-plane"], PLACEMENT)
    assert cal.view == "theta=-30"
    near = volume_points((-20.0, 20.0), (5.0, 45.0), (-6.0, 6.0), 7)
    assert reprojection_error(cal.camera, truth, near).rms_px < 0.2


def test_run_files_that_are_not_calibrations_are_refused(tmp_path) -> None:
    write_run(tmp_path / "forced.h5", kind="forced")
    with pytest.raises(CalibrationError, match="run kind = 'forced' is not a calibration run"):
        mean_calibration_image(tmp_path / "forced.h5")
    write_run(tmp_path / "empty.h5", frames=0)
    with pytest.raises(CalibrationError, match="holds no camera frames"):
        mean_calibration_image(tmp_path / "empty.h5")
