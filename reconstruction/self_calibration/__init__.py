"""Volume self-calibration of the views from the flame images (see docs/self-calibration.md)."""

from reconstruction.self_calibration.correction import CorrectedCamera, ImageCorrection
from reconstruction.self_calibration.disparity import DisparityMap, DisparitySettings, measure_disparity
from reconstruction.self_calibration.registration import WarpFit, register_warp
from reconstruction.self_calibration.self_calibrate import (
    SelfCalibrationResult,
    SelfCalibrationSettings,
    judge_reprojections,
    self_calibrate,
)

__all__ = [
    "CorrectedCamera",
    "DisparityMap",
    "DisparitySettings",
    "ImageCorrection",
    "SelfCalibrationResult",
    "SelfCalibrationSettings",
    "WarpFit",
    "judge_reprojections",
    "measure_disparity",
    "register_warp",
    "self_calibrate",
]
