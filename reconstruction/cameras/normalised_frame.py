"""The normalised coordinates shared by the polynomial-type cameras (Soloff polynomial, rational).

World points are normalised by the centre and half-range of the calibration data, pixels by the image
centre and half-size, so that the least-squares fits are well conditioned; the models' coefficients are
over these normalised coordinates.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from reconstruction.cameras.fit_report import FitReport


class NormalisedFrame:
    """Image shape, world and pixel normalisation, and the fit record of a fitted camera model."""

    def _set_frame(
        self,
        image_shape: Sequence[int],
        world_centre_mm: Sequence[float],
        world_scale_mm: Sequence[float],
        fit_report: FitReport | None,
        fit_summary: dict | None,
    ) -> None:
        rows, cols = (int(n) for n in image_shape)
        if rows <= 0 or cols <= 0:
            raise ValueError(f"image_shape must be positive (rows, cols), got {tuple(image_shape)}")
        scale = np.asarray(world_scale_mm, dtype=np.float64)
        if scale.shape != (3,) or np.any(scale <= 0):
            raise ValueError(f"world_scale_mm must be 3 positive numbers, got {world_scale_mm}")
        self._image_shape = (rows, cols)
        self.world_centre_mm = np.asarray(world_centre_mm, dtype=np.float64).reshape(3)
        self.world_scale_mm = scale
        self.image_centre_px = np.array([(cols - 1) / 2.0, (rows - 1) / 2.0])
        self.image_scale_px = max(rows, cols) / 2.0
        self.fit_report = fit_report
        self.fit_summary = fit_report.summary() if fit_report is not None else fit_summary

    @property
    def image_shape(self) -> tuple[int, int]:
        return self._image_shape

    def normalised_points(self, points_mm: np.ndarray) -> np.ndarray:
        """World points (N, 3) mm in the model's normalised coordinates."""
        p = np.asarray(points_mm, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points_mm must be shaped (N, 3), got {p.shape}")
        return (p - self.world_centre_mm) / self.world_scale_mm

    def pixels(self, uv_normalised: np.ndarray) -> np.ndarray:
        """Normalised image coordinates (N, 2) as pixels."""
        return self.image_centre_px + self.image_scale_px * uv_normalised

    def frame_dict(self) -> dict:
        """The frame's part of ``to_dict()``."""
        return {
            "image_shape": list(self.image_shape),
            "world_centre_mm": self.world_centre_mm.tolist(),
            "world_scale_mm": self.world_scale_mm.tolist(),
        }
