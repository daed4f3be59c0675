"""Two-orientation calibration (thesis 6.2.2): wide views calibrated on a plate turned to face them.

The thesis lost its +-70 degree views because the plate, facing theta = 0, is seen almost edge-on there
(foreshortened, far out of focus at its ends, distorted by the glass). Its proposal: turn the plate to
face the wide views, and link the turned orientation to the main one through a view that sees both.

1. The **link view** is calibrated on the main orientation (the global frame: the plate's design
   placement). Its image of the turned plate gives that plate's pose in the global frame: the pose
   (rotation vector and translation, 6 parameters) that makes the link camera project the turned plate's
   dots onto where they were seen, by robust least squares (soft-L1) from the nominal turn.
2. Each **wide view** is fitted on the turned plate *in that plate's own frame* (its planes are z = 0 and
   z = -gap there, so the Z-degree rule of the polynomial model holds; fitted in global coordinates a
   turned plate leaves the Z dependence undetermined) and used in the global frame through the pose
   (:class:`~reconstruction.calib_diagnostics.framed.FramedCamera`).

The link's quality: the turned plate's reprojection residual in the link view, and (simulation) the
pose's error against the true placement, as the displacement of the plate's dots (mm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from reconstruction.calib_diagnostics.framed import FramedCamera, PlatePose
from reconstruction.calibration.plate import DualPlanePlate, PlatePlacement
from reconstruction.calibration.view import PlateObservation, ViewCalibration, fit_camera, observe_plate
from reconstruction.camera_errors import CalibrationError


@dataclass(frozen=True)
class LinkFit:
    """The turned plate's pose found through the link view."""

    pose: PlatePose
    residual_px: np.ndarray  # (K,) per turned-plate dot in the link view
    n_dots: int

    @property
    def rms_px(self) -> float:
        return float(np.sqrt(np.mean(self.residual_px**2)))

    def dot_error_mm(self, plate: DualPlanePlate, truth) -> float:
        """RMS displacement (mm) of the plate's dots between this pose and the true one."""
        local = plate.dots(PlatePlacement()).local_mm
        true_pose = truth if isinstance(truth, PlatePose) else PlatePose.from_placement(truth)
        d = self.pose.to_global(local) - true_pose.to_global(local)
        return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def link_pose(link_camera, observation: PlateObservation, nominal: PlatePlacement) -> LinkFit:
    """The pose of the plate seen in ``observation`` (identified in its own frame) through the calibrated
    ``link_camera`` (global frame), starting from ``nominal``."""
    local = observation.dots.local_mm
    seen = observation.image_px
    if len(local) < 6:
        raise CalibrationError(f"link view: {len(local)} turned-plate dots identified, at least 6 are needed")

    def residual(vector: np.ndarray) -> np.ndarray:
        return (link_camera.project(PlatePose.from_vector(vector).to_global(local)) - seen).ravel()

    start = PlatePose.from_placement(nominal).to_vector()
    fit = least_squares(residual, start, loss="soft_l1", f_scale=0.5, x_scale=[0.01] * 3 + [1.0] * 3)
    pose = PlatePose.from_vector(fit.x)
    res = np.linalg.norm(residual(fit.x).reshape(-1, 2), axis=1)
    return LinkFit(pose, res, len(local))


def observe_turned(
    image: np.ndarray, plate: DualPlanePlate, view_angle_deg: float | None, turned_yaw_deg: float, view: str
) -> PlateObservation:
    """Identify the turned plate's dots in its own frame (world = plate frame)."""
    relative = None if view_angle_deg is None else view_angle_deg - turned_yaw_deg
    return observe_plate(image, plate, PlatePlacement(), view=view, view_angle_deg=relative)


def calibrate_turned_view(
    observations: list[PlateObservation],
    image_shape,
    pose: PlatePose,
    *,
    order: int = 3,
    view: str = "view",
) -> ViewCalibration:
    """Fit a wide view on the turned plate in its own frame; the camera is framed by ``pose``."""
    cal = fit_camera(observations, image_shape, model="polynomial", order=order, view=view)
    return ViewCalibration(
        view=cal.view,
        model="framed-polynomial",
        camera=FramedCamera(cal.camera, pose),
        report=cal.report,
        observations=cal.observations,
    )
