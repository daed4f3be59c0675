"""Calibration images from run files: the mean of a calibration run's frames, and its view angle.

The thesis averaged 50 calibration frames per view (4.5); a run file of kind ``calibration`` (or
``calibration_repeat``) holds those frames in ``/camera/frames`` and the view angle in its root
attributes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from foundation.errors import RunFileError
from foundation.run_reader import RunReader
from reconstruction.calibration.plate import DualPlanePlate, PlatePlacement
from reconstruction.calibration.view import ViewCalibration, calibrate_view
from reconstruction.cameras.errors import CalibrationError

CALIBRATION_KINDS = ("calibration", "calibration_repeat")


@dataclass(frozen=True)
class CalibrationImage:
    """The mean image of a calibration run (counts) with where it came from."""

    image: np.ndarray
    view_angle_deg: float | None
    n_frames: int
    source: str

    @property
    def view(self) -> str:
        if self.view_angle_deg is None:
            return Path(self.source).stem
        return f"theta={self.view_angle_deg:+.0f}"


def mean_calibration_image(path: str | Path) -> CalibrationImage:
    """Average the frames of a complete calibration run file (read in chunks, float64)."""
    with RunReader(path) as run:
        if run.kind not in CALIBRATION_KINDS:
            raise CalibrationError(
                f"{path}: run kind = {run.kind!r} is not a calibration run {CALIBRATION_KINDS}"
            )
        try:
            frames = run.frames()
        except RunFileError as exc:
            raise CalibrationError(f"{exc} (the calibration run holds no camera frames)") from None
        return CalibrationImage(
            image=frames.mean_counts(),
            view_angle_deg=run.metadata().view_angle_deg,
            n_frames=frames.count,
            source=str(path),
        )


def calibrate_run(
    path: str | Path, plate: DualPlanePlate, placement: PlatePlacement | None = None, **options
) -> ViewCalibration:
    """Calibrate the view of a calibration run: its mean image, named and angled from the run file.

    ``options`` go to :func:`~reconstruction.calibration.view.calibrate_view` (``model``, ``order``,
    operator hints...); ``view`` and ``view_angle_deg`` default to the run's.
    """
    mean = mean_calibration_image(path)
    options.setdefault("view", mean.view)
    options.setdefault("view_angle_deg", mean.view_angle_deg)
    return calibrate_view(mean.image, plate, placements=placement, **options)
