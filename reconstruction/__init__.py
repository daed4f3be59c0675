"""Tomographic reconstruction of chemiluminescence: cameras, calibration, projectors, algorithms.

Reads arrays and run files; never imports ``instruments`` or ``acquisition``.
"""

from reconstruction.calibration import (
    PLATES,
    DualPlanePlate,
    PlatePlacement,
    ViewCalibration,
    calibrate_run,
    calibrate_view,
    detect_dots,
    fit_camera,
    observe_plate,
    plate_by_name,
    reprojection_error,
    volume_points,
)
from reconstruction.cameras.base import Camera, RationalMap
from reconstruction.cameras.errors import CalibrationError, CameraFileError
from reconstruction.cameras.io import (
    camera_from_dict,
    load_camera_json,
    read_camera_h5,
    save_camera_json,
    write_camera_h5,
)
from reconstruction.cameras.pinhole import PinholeCamera
from reconstruction.cameras.polynomial import PolynomialCamera
from reconstruction.cameras.rational import RationalCamera
from reconstruction.cameras.two_plane import TwoPlaneCamera
from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid
from reconstruction.phantoms import ConicalSheetPhantom, reference_phantom
from reconstruction.postprocess import scale_to_max, smooth
from reconstruction.projectors.matrix_free import Projector
from reconstruction.quality import quality
from reconstruction.reconstruct import METHODS, reconstruct

__all__ = [
    "METHODS",
    "PLATES",
    "CalibrationError",
    "Camera",
    "CameraFileError",
    "ConicalSheetPhantom",
    "DualPlanePlate",
    "Grid",
    "PinholeCamera",
    "PlatePlacement",
    "PolynomialCamera",
    "Projector",
    "RationalCamera",
    "RationalMap",
    "ReconstructionError",
    "TwoPlaneCamera",
    "ViewCalibration",
    "calibrate_run",
    "calibrate_view",
    "camera_from_dict",
    "detect_dots",
    "fit_camera",
    "load_camera_json",
    "observe_plate",
    "plate_by_name",
    "quality",
    "read_camera_h5",
    "reconstruct",
    "reference_phantom",
    "reprojection_error",
    "save_camera_json",
    "scale_to_max",
    "smooth",
    "volume_points",
    "write_camera_h5",
]
