"""Camera calibration from images of a dual-plane dot plate (see docs/calibration.md)."""

from foundation.lazy_exports import lazy_exports

__all__ = [
    "PLATES",
    "Assignment",
    "CalibrationImage",
    "CalibrationError",
    "DualPlanePlate",
    "PlateDots",
    "PlateObservation",
    "PlatePlacement",
    "ReprojectionError",
    "ViewCalibration",
    "assign_dots",
    "calibrate_run",
    "calibrate_view",
    "fit_camera",
    "fit_pinhole",
    "mean_calibration_image",
    "observe_plate",
    "plate_by_name",
    "reprojection_error",
    "volume_points",
]

lazy_exports(
    __name__,
    {
        "ReprojectionError": ".accuracy",
        "reprojection_error": ".accuracy",
        "volume_points": ".accuracy",
        "Assignment": ".assign",
        "assign_dots": ".assign",
        "fit_pinhole": ".pinhole_fit",
        "PLATES": ".plate",
        "DualPlanePlate": ".plate",
        "PlateDots": ".plate",
        "PlatePlacement": ".plate",
        "plate_by_name": ".plate",
        "CalibrationImage": ".runs",
        "calibrate_run": ".runs",
        "mean_calibration_image": ".runs",
        "PlateObservation": ".view",
        "ViewCalibration": ".view",
        "calibrate_view": ".view",
        "fit_camera": ".view",
        "observe_plate": ".view",
        "CalibrationError": "..cameras.errors",
    },
)
