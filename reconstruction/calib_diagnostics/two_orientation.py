"""Two-orientation calibration (thesis 6.2.2): wide views calibrated on a plate turned to face them.

The thesis lost its +-70 degree views because the plate, facing theta = 0, is seen almost edge-on there
(foreshortened, far out of focus at its ends, distorted by the glass). Its proposal: turn the plate to
face the wide views, and link the turned orientation to the main one through a view that sees both.

1. The **link view** sees both orientations. Its camera and the turned plate's pose in the global frame
   (the main plate's design placement) are fitted together: for a trial pose (rotation vector and
   translation, 6 parameters) the turned dots get global positions, one polynomial camera (order 3,
   quadratic in Z: two orientations fix it) is fitted by linear least squares to the dots of both
   orientations, and the pose minimises the residuals (soft-L1, from the nominal turn; variable
   projection). Fitting the pose through a camera calibrated on the main plate alone instead extrapolates
   that camera to the turned plate's depths (tested: 0.7-0.9 mm pose errors).
   The link view's own camera is then fitted (``model``) to both orientations.
2. Each **wide view** is fitted on the turned plate *in that plate's own frame* (its planes are z = 0 and
   z = -gap there, so the Z-degree rule holds; fitted in global coordinates a turned plate leaves the Z
   dependence undetermined) and used in the global frame through the pose
   (:class:`~reconstruction.calib_diagnostics.framed.FramedCamera`). With images of the main
   orientation, their dots are identified by that camera's prediction and one camera is fitted to both
   orientations in the global frame.

The camera model defaults to the rational polynomial camera
(:class:`~reconstruction.cameras.rational.RationalCamera`): at +-70 degrees through the glass the
polynomial cannot follow the refraction (0.18 px at best, fitted to the exact projection; the rational
model 0.003 px), which is what kept the wide views 4-5x worse than +-30 before.

The link's quality: the turned plate's reprojection residual in the link view, and (simulation) the
pose's error against the true placement, as the displacement of the plate's dots (mm).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import cKDTree

from analysis.dots import detect_dots
from reconstruction.calib_diagnostics.framed import FramedCamera, PlatePose
from reconstruction.calibration.plate import DualPlanePlate, PlatePlacement
from reconstruction.calibration.view import PlateObservation, ViewCalibration, fit_camera, observe_plate
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.polynomial import monomial_terms

# the polynomial cannot follow the refraction at +-70 degrees (docs/calibration-diagnostics.md)
DEFAULT_MODEL = "rational"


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


def _design(points_n: np.ndarray, terms) -> np.ndarray:
    return np.stack([points_n[:, 0] ** a * points_n[:, 1] ** b * points_n[:, 2] ** c for a, b, c in terms], 1)


def link_joint(
    main: Sequence[PlateObservation],
    turned: Sequence[PlateObservation],
    image_shape,
    nominal: PlatePlacement,
    *,
    order: int = 3,
    model: str = DEFAULT_MODEL,
    view: str = "link",
) -> tuple[LinkFit, ViewCalibration]:
    """Fit the link view's camera and the turned plate's pose together (see the module docstring).

    ``main``: observations of the main orientation (world = global). ``turned``: observations of the
    turned plate identified in its own frame (``dots.world_mm`` in the plate frame, a traverse moving
    along its local z). Returns the link fit and the link view's calibration (``model``) on both
    orientations.
    """
    main, turned = list(main), list(turned)
    if not main or not turned:
        raise CalibrationError(f"view {view!r}: the link view needs images of both plate orientations")
    w_main = np.vstack([o.dots.world_mm for o in main])
    i_main = np.vstack([o.image_px for o in main])
    l_turn = np.vstack([o.dots.world_mm for o in turned])
    i_turn = np.vstack([o.image_px for o in turned])
    if len(l_turn) < 10:
        raise CalibrationError(
            f"view {view!r}: {len(l_turn)} turned-plate dots identified, at least 10 needed"
        )
    terms = monomial_terms(order, 2)
    centre = w_main.mean(axis=0)
    scale = np.maximum(np.ptp(w_main, axis=0) / 2, 1.0)
    image = np.vstack([i_main, i_turn])

    def residual(vector: np.ndarray) -> np.ndarray:
        world = np.vstack([w_main, PlatePose.from_vector(vector).to_global(l_turn)])
        design = _design((world - centre) / scale, terms)
        coef = np.linalg.lstsq(design, image, rcond=None)[0]
        return (design @ coef - image).ravel()

    start = PlatePose.from_placement(nominal).to_vector()
    fit = least_squares(residual, start, loss="soft_l1", f_scale=0.3, x_scale=[0.01] * 3 + [1.0] * 3)
    pose = PlatePose.from_vector(fit.x)
    framed = to_global(turned, pose)
    cal = fit_camera(main + framed, image_shape, model=model, order=order, z_order=2, view=view)
    res = np.linalg.norm(cal.camera.project(pose.to_global(l_turn)) - i_turn, axis=1)
    return LinkFit(pose, res, len(l_turn)), cal


def along_normal(
    observations: Sequence[PlateObservation], offsets_mm: Sequence[float]
) -> list[PlateObservation]:
    """Observations in the plate frame of a traverse along the plate normal: dot z moved by each offset."""
    return [
        PlateObservation(
            o.view,
            o.placement,
            replace(o.dots, world_mm=o.dots.world_mm + [0.0, 0.0, float(d)]),
            o.image_px,
            o.detected,
            o.parallax_pitch,
        )
        for o, d in zip(observations, offsets_mm, strict=True)
    ]


def observe_predicted(
    image: np.ndarray,
    plate: DualPlanePlate,
    placement: PlatePlacement,
    camera,
    *,
    tolerance: float = 0.25,
    view: str = "view",
) -> PlateObservation:
    """Identify a plate's dots by where ``camera`` predicts them (no origin marker needed).

    On a wide view the main plate is seen almost edge-on: its marker is often ambiguous among blurred,
    merged dots and the automatic identification refuses it. Once the view is calibrated on the turned
    plate, its camera predicts every main-plate dot; each claims the nearest detected dot within
    ``tolerance`` of the local predicted dot spacing, if that detected dot is claimed by no other.
    """
    detected = detect_dots(image, dots_bright=plate.dots_bright, view=view)
    table = plate.dots(placement)
    predicted = camera.project(table.world_mm)
    rows, cols = camera.image_shape
    ok = np.all(np.isfinite(predicted), axis=1)
    ok &= (
        (predicted[:, 0] >= 0)
        & (predicted[:, 0] <= cols - 1)
        & (predicted[:, 1] >= 0)
        & (predicted[:, 1] <= rows - 1)
    )
    idx = np.flatnonzero(ok)
    if idx.size < 2 or len(detected) == 0:
        raise CalibrationError(f"view {view!r}: no predicted dot of the plate falls on a detected dot")
    pred = predicted[idx]
    spacing = cKDTree(pred).query(pred, k=2)[0][:, 1]
    dist, nearest = cKDTree(detected.centres_px).query(pred)
    hit = dist < tolerance * spacing
    counts = np.bincount(nearest[hit], minlength=len(detected))
    hit &= counts[nearest] == 1
    keep = idx[hit]
    return PlateObservation(
        view=view,
        placement=placement,
        dots=table.select(keep),
        image_px=detected.centres_px[nearest[hit]],
        detected=detected,
        parallax_pitch=float("nan"),
    )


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
    model: str = DEFAULT_MODEL,
    view: str = "view",
) -> ViewCalibration:
    """Fit a wide view on the turned plate in its own frame; the camera is framed by ``pose``."""
    cal = fit_camera(observations, image_shape, model=model, order=order, view=view)
    return ViewCalibration(
        view=cal.view,
        model=f"framed-{model}",
        camera=FramedCamera(cal.camera, pose),
        report=cal.report,
        observations=cal.observations,
    )


def to_global(observations: Sequence[PlateObservation], pose: PlatePose) -> list[PlateObservation]:
    """Plate-frame observations with their dots moved into the global frame by ``pose``."""
    return [
        PlateObservation(
            o.view,
            o.placement,
            replace(o.dots, world_mm=pose.to_global(o.dots.world_mm)),
            o.image_px,
            o.detected,
            o.parallax_pitch,
        )
        for o in observations
    ]


def calibrate_wide_view(
    turned: Sequence[PlateObservation],
    image_shape,
    pose: PlatePose,
    *,
    plate: DualPlanePlate | None = None,
    main_images: Sequence[np.ndarray] = (),
    main_placements: Sequence[PlatePlacement] = (),
    order: int = 3,
    model: str = DEFAULT_MODEL,
    view: str = "wide",
) -> ViewCalibration:
    """Calibrate a wide view on the turned plate (plate frame, framed by ``pose``), then, if images of
    the main orientation are given, identify its dots by prediction (:func:`observe_predicted`) and fit
    one camera (``model``; its default Z degree) to both orientations in the global frame."""
    first = calibrate_turned_view(list(turned), image_shape, pose, order=order, model=model, view=view)
    main_obs = []
    for k, (image, placement) in enumerate(zip(main_images, main_placements, strict=True)):
        try:
            obs = observe_predicted(image, plate, placement, first.camera, view=f"{view} main image {k}")
        except CalibrationError:
            continue
        if len(obs.dots) >= 10:
            main_obs.append(obs)
    if not main_obs:
        return first
    return fit_camera(main_obs + to_global(turned, pose), image_shape, model=model, order=order, view=view)
