"""Calibrate one camera view from its calibration image(s): detect, identify, fit, report."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from analysis.dots import DetectedDots, DetectorSettings, DotImageError, detect_dots
from reconstruction.calibration.assign import assign_dots
from reconstruction.calibration.pinhole_fit import fit_pinhole
from reconstruction.calibration.plate import PLANE_NAMES, DualPlanePlate, PlateDots, PlatePlacement
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.fit_report import FitReport
from reconstruction.cameras.polynomial import PolynomialCamera, monomial_terms
from reconstruction.cameras.rational import DEFAULT_DENOMINATOR_ORDER, RationalCamera, denominator_terms
from reconstruction.cameras.two_plane import TwoPlaneCamera

MODELS = ("polynomial", "rational", "pinhole", "two_plane")
MIN_DOTS_PER_PLANE = 10  # a cubic in X and Y has 10 coefficients per Z level
MIN_PLANES = 2  # a 3D camera needs the dots on at least two depths


@dataclass(frozen=True)
class PlateObservation:
    """The identified dots of one calibration image: ``dots[k]`` was seen at ``image_px[k]``."""

    view: str
    placement: PlatePlacement
    dots: PlateDots
    image_px: np.ndarray
    detected: DetectedDots  # everything the detector found, identified or not
    parallax_pitch: float

    def count_by_plane(self) -> dict[str, int]:
        return {name: int(np.count_nonzero(self.dots.plane == p)) for p, name in enumerate(PLANE_NAMES)}


@dataclass(frozen=True)
class ViewCalibration:
    """A fitted camera with the dots it was fitted to and their residuals (``report``, px)."""

    view: str
    model: str
    camera: object
    report: FitReport
    observations: tuple[PlateObservation, ...]

    @property
    def world_mm(self) -> np.ndarray:
        return np.vstack([o.dots.world_mm for o in self.observations])

    @property
    def image_px(self) -> np.ndarray:
        return np.vstack([o.image_px for o in self.observations])

    def summary(self) -> dict:
        """JSON-ready result: view, model, dot counts, residual figures and the camera's parameters."""
        return {
            "view": self.view,
            "model": self.model,
            "dots": [o.count_by_plane() for o in self.observations],
            **self.report.summary(),
            "camera": self.camera.to_dict(),
        }


def observe_plate(
    image: np.ndarray,
    plate: DualPlanePlate,
    placement: PlatePlacement | None = None,
    *,
    view: str = "image",
    origin_px: tuple[float, float] | None = None,
    x_neighbour_px: tuple[float, float] | None = None,
    y_neighbour_px: tuple[float, float] | None = None,
    view_angle_deg: float | None = None,
    settings: DetectorSettings | None = None,
) -> PlateObservation:
    """Detect the dots of ``plate`` in ``image`` and give each its identity and world position.

    ``view_angle_deg`` is the rig's view angle of the camera (the plate's yaw is subtracted here).
    """
    placement = placement or PlatePlacement()
    try:
        detected = detect_dots(image, dots_bright=plate.dots_bright, settings=settings, view=view)
    except DotImageError as exc:  # an unusable image: the view cannot be calibrated
        raise CalibrationError(str(exc)) from exc
    if len(detected) < MIN_DOTS_PER_PLANE * MIN_PLANES:
        raise CalibrationError(
            f"view {view!r}: found {len(detected)} dots in the calibration image, at least "
            f"{MIN_DOTS_PER_PLANE * MIN_PLANES} are needed (is the plate lit, in focus and in view?)"
        )
    relative = None if view_angle_deg is None else view_angle_deg - placement.yaw_deg
    assignment = assign_dots(
        detected,
        plate,
        origin_px=origin_px,
        x_neighbour_px=x_neighbour_px,
        y_neighbour_px=y_neighbour_px,
        view_angle_deg=relative,
        view=view,
    )
    table = plate.dots(placement)
    lookup = {key: k for k, key in enumerate(table.keys())}
    rows = [
        lookup[(int(p), int(r), int(c))]
        for p, r, c in zip(assignment.plane, assignment.row, assignment.col, strict=True)
    ]
    return PlateObservation(
        view=view,
        placement=placement,
        dots=table.select(np.asarray(rows, dtype=np.int64)),
        image_px=detected.centres_px[assignment.detected_index],
        detected=detected,
        parallax_pitch=assignment.parallax_pitch,
    )


def fit_camera(
    observations: Sequence[PlateObservation],
    image_shape: Sequence[int],
    *,
    model: str = "polynomial",
    order: int = 3,
    z_order: int | None = None,
    view: str = "view",
) -> ViewCalibration:
    """Fit ``model`` (``polynomial``, ``rational``, ``pinhole`` or the thesis's ``two_plane``) to the
    identified dots of one or more images of the same view (``z_order``: polynomial and rational
    numerators; the rational camera's denominator is quadratic where the points determine it, else linear:
    see :mod:`reconstruction.cameras.rational`)."""
    if model not in MODELS:
        raise CalibrationError(f"view {view!r}: model = {model!r} is not one of {MODELS}")
    observations = tuple(observations)
    world = np.vstack([o.dots.world_mm for o in observations])
    image = np.vstack([o.image_px for o in observations])
    planes = {}
    for k, o in enumerate(observations):
        for p in np.unique(o.dots.plane):
            planes[(k, int(p))] = int(np.count_nonzero(o.dots.plane == p))
    usable = sum(n >= MIN_DOTS_PER_PLANE for n in planes.values())
    counts = (
        ", ".join(
            f"{PLANE_NAMES[p]}{f' (image {k})' if len(observations) > 1 else ''}: {n}"
            for (k, p), n in sorted(planes.items())
        )
        or "none"
    )
    if usable < MIN_PLANES:
        raise CalibrationError(
            f"view {view!r}: too few identified plate dots ({counts}); a 3D calibration needs at least "
            f"{MIN_DOTS_PER_PLANE} dots on each of {MIN_PLANES} planes"
        )
    if model in ("polynomial", "rational"):
        z = 1 if z_order is None else z_order
        n_terms = len(monomial_terms(order, z))
        if model == "rational":
            n_terms += len(denominator_terms(min(DEFAULT_DENOMINATOR_ORDER, order), z))
        if world.shape[0] < 2 * n_terms:
            raise CalibrationError(
                f"view {view!r}: {world.shape[0]} identified dots ({counts}); a {model} camera of order "
                f"{order} needs at least {2 * n_terms} (twice its {n_terms} coefficients per axis)"
            )
        try:
            if model == "polynomial":
                camera = PolynomialCamera.fit(world, image, image_shape, order, z_order=z_order)
            else:
                camera = RationalCamera.fit(world, image, image_shape, order, z_order=z_order)
        except CalibrationError as exc:
            raise CalibrationError(f"view {view!r}: {exc}") from None
        report = camera.fit_report
    elif model == "two_plane":
        try:
            camera = TwoPlaneCamera.fit(world, image, image_shape, order)
        except CalibrationError as exc:
            raise CalibrationError(f"view {view!r}: {exc}") from None
        report = camera.fit_report
    else:
        camera, report = fit_pinhole(world, image, image_shape)
    return ViewCalibration(view=view, model=model, camera=camera, report=report, observations=observations)


def _per_image(value, n: int, name: str, view: str) -> list:
    """A hint given once (one ``(u, v)`` point, or None) or as a list with one entry per image."""
    if value is None:
        return [None] * n
    if len(value) == 2 and all(np.isscalar(v) for v in value):
        return [tuple(float(v) for v in value)] * n
    if len(value) != n:
        raise CalibrationError(f"view {view!r}: {name} has {len(value)} entries for {n} images")
    return list(value)


def calibrate_view(
    images: np.ndarray | Sequence[np.ndarray],
    plate: DualPlanePlate,
    *,
    placements: PlatePlacement | Sequence[PlatePlacement] | None = None,
    model: str = "polynomial",
    order: int = 3,
    z_order: int | None = None,
    view: str = "view",
    origin_px=None,
    x_neighbour_px=None,
    y_neighbour_px=None,
    view_angle_deg: float | None = None,
    settings: DetectorSettings | None = None,
) -> ViewCalibration:
    """Calibrate one view from a (mean) calibration image, or several with the plate moved between them.

    ``placements`` gives the plate's position for each image (default: the placement in the global frame of docs/conventions.md). The
    operator hints (``origin_px``...) are one point for every image or one per image; without them the
    plate's origin marker is used. ``view_angle_deg`` (optional) resolves wide-view parallax. Raises
    :class:`CalibrationError` naming ``view`` when too few dots are found or the fit is impossible.
    """
    if isinstance(images, np.ndarray) and images.ndim == 2:
        images = [images]
    images = list(images)
    if not images:
        raise CalibrationError(f"view {view!r}: no calibration image given")
    shapes = {np.shape(im) for im in images}
    if len(shapes) != 1:
        raise CalibrationError(f"view {view!r}: calibration images of mixed sizes {sorted(shapes)}")
    if placements is None or isinstance(placements, PlatePlacement):
        placements = [placements or PlatePlacement()] * len(images)
    placements = list(placements)
    if len(placements) != len(images):
        raise CalibrationError(f"view {view!r}: {len(images)} images but {len(placements)} plate placements")
    n = len(images)
    hints = [
        _per_image(h, n, name, view)
        for h, name in (
            (origin_px, "origin_px"),
            (x_neighbour_px, "x_neighbour_px"),
            (y_neighbour_px, "y_neighbour_px"),
        )
    ]
    observations = [
        observe_plate(
            im,
            plate,
            pl,
            view=view if n == 1 else f"{view} image {k}",
            origin_px=hints[0][k],
            x_neighbour_px=hints[1][k],
            y_neighbour_px=hints[2][k],
            view_angle_deg=view_angle_deg,
            settings=settings,
        )
        for k, (im, pl) in enumerate(zip(images, placements, strict=True))
    ]
    return fit_camera(observations, shapes.pop(), model=model, order=order, z_order=z_order, view=view)
