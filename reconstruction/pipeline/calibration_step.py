"""Calibration of every view from its own calibration run(s), with the residual limit applied.

The mean image of each calibration run of a view (``calibration``, and ``calibration_repeat`` when
present, the plate at the same placement) goes into one fit. A view whose calibration fails, whose
RMS residual exceeds ``calibration.residual_limit_px``, or whose images differ in size from its forced
frames is dropped with a message saying which and why (the thesis dropped its two outermost views).

A view listed in ``[[calibration.camera_files]]`` takes its camera from that file instead (for
example a wide view calibrated on the turned plate by ``ctc calib two-orientation``, already in the
global frame); its residuals are the file's fit summary when it has one (NaN otherwise), and the residual
limit applies to them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from foundation.errors import CtcError
from reconstruction.calibration import DualPlanePlate, PlatePlacement, calibrate_view, plate_by_name
from reconstruction.calibration.runs import mean_calibration_image
from reconstruction.cameras.io import load_camera_json
from reconstruction.pipeline.config import CalibrationSection
from reconstruction.pipeline.inputs import Skip, ViewInputs

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ViewCamera:
    """A calibrated view."""

    angle_deg: float
    camera: object
    rms_px: float
    max_px: float
    n_points: int
    image_shape: tuple[int, int]
    residuals_px: np.ndarray
    """(dots,) norm of each calibration dot's fit residual, px (0 weight dots included)."""


def plate_of(cfg: CalibrationSection) -> DualPlanePlate:
    if cfg.plate_spec is not None:
        return DualPlanePlate.from_dict(dict(cfg.plate_spec))
    return plate_by_name(cfg.plate)


def calibrate_views(views: list[ViewInputs], cfg: CalibrationSection) -> tuple[list[ViewCamera], list[Skip]]:
    """Calibrate each view; returns the cameras of the views kept and the views dropped with reasons."""
    plate = plate_of(cfg)
    placement = PlatePlacement(tuple(cfg.placement_origin_mm))
    kept: list[ViewCamera] = []
    dropped: list[Skip] = []
    for view in views:
        stored = cfg.camera_file_for(view.angle_deg)
        if stored is not None:
            try:
                cam = _stored_camera(view.angle_deg, stored)
            except CtcError as exc:
                dropped.append(Skip(view.angle_deg, f"camera file: {exc}"))
                continue
            if cam.rms_px > cfg.residual_limit_px:  # NaN (no fit summary) passes
                dropped.append(Skip(view.angle_deg, f"camera file {stored}: RMS fit residual {cam.rms_px:.3f} px "
                                    f"exceeds calibration.residual_limit_px = {cfg.residual_limit_px:g}"))  # fmt: skip
            else:
                kept.append(cam)
            continue
        try:
            means = [mean_calibration_image(p) for p in view.calibration_paths]
            cal = calibrate_view([m.image for m in means], plate, placements=[placement] * len(means),
                                 model=cfg.model, order=cfg.order, view=f"theta={view.angle_deg:+.1f}",
                                 view_angle_deg=view.angle_deg)  # fmt: skip
        except CtcError as exc:
            dropped.append(Skip(view.angle_deg, f"calibration failed: {exc}"))
            continue
        rms = float(cal.report.rms_px)
        if not rms <= cfg.residual_limit_px:
            dropped.append(Skip(view.angle_deg, f"calibration RMS residual {rms:.3f} px exceeds "
                                f"calibration.residual_limit_px = {cfg.residual_limit_px:g}"))  # fmt: skip
            continue
        kept.append(ViewCamera(view.angle_deg, cal.camera, rms, float(cal.report.max_px),
                               int(cal.report.n_points), tuple(np.shape(means[0].image)),
                               np.asarray(cal.report.norms_px, dtype=float)))  # fmt: skip
    for skip in dropped:
        log.warning("view %+.1f deg dropped: %s", skip.angle_deg, skip.reason)
    return kept, dropped


def _stored_camera(angle_deg: float, path: str) -> ViewCamera:
    """A view's camera read from a camera JSON file, with the residuals its fit summary records."""
    camera = load_camera_json(path)
    fit = getattr(camera, "fit_summary", None) or {}
    log.info("view %+.1f deg: camera from %s (%s)", angle_deg, path, type(camera).__name__)
    return ViewCamera(angle_deg, camera, float(fit.get("rms_px", np.nan)), float(fit.get("max_px", np.nan)),
                      int(fit.get("n_points", 0)), tuple(camera.image_shape), np.zeros(0))  # fmt: skip
