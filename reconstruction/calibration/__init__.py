"""Camera calibration from images of a dual-plane dot plate (see docs/calibration.md)."""

from reconstruction.calibration.accuracy import ReprojectionError, reprojection_error, volume_points
from reconstruction.calibration.assign import Assignment, assign_dots
from reconstruction.calibration.detect import DetectedDots, DetectorSettings, detect_dots
from reconstruction.calibration.pinhole_fit import fit_pinhole
from reconstruction.calibration.plate import PLATES, DualPlanePlate, PlateDots, PlatePlacement, plate_by_name
from reconstruction.calibration.runs import CalibrationImage, calibrate_run, mean_calibration_image
from reconstruction.calibration.view import (
    PlateObservation,
    ViewCalibration,
    calibrate_view,
    fit_camera,
    observe_plate,
)
from reconstruction.cameras.errors import CalibrationError

__all__ = [
    "PLATES",
    "Assignment",
    "CalibrationImage",
    "CalibrationError",
    "DetectedDots",
    "DetectorSettings",
    "DualPlanePlate",
    "PlateDots",
    "PlateObservation",
    "PlatePlacement",
    "ReprojectionError",
    "ViewCalibration",
    "assign_dots",
    "calibrate_run",
    "calibrate_view",
    "detect_dots",
    "fit_camera",
    "fit_pinhole",
    "mean_calibration_image",
    "observe_plate",
    "plate_by_name",
    "reprojection_error",
    "volume_points",
]
