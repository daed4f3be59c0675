"""Volume self-calibration of the views from the flame images (see docs/self-calibration.md)."""

from foundation.lazy_exports import lazy_exports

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

lazy_exports(
    __name__,
    {
        "CorrectedCamera": ".correction",
        "ImageCorrection": ".correction",
        "DisparityMap": ".disparity",
        "DisparitySettings": ".disparity",
        "measure_disparity": ".disparity",
        "WarpFit": ".registration",
        "register_warp": ".registration",
        "SelfCalibrationResult": ".self_calibrate",
        "SelfCalibrationSettings": ".self_calibrate",
        "judge_reprojections": ".self_calibrate",
        "self_calibrate": ".self_calibrate",
    },
)
