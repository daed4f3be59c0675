"""How well a fitted camera model reproduces the points it was fitted to."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FitReport:
    """Residuals of a camera fit, in px.

    ``residuals_px`` (N, 2) is measured minus modelled position of every point; ``weights`` (N,) are the
    robust weights (0 = rejected as an outlier). ``rms_px`` and ``max_px`` are over the accepted points
    (weight > 0), ``rms_all_px`` over every point.
    """

    residuals_px: np.ndarray
    weights: np.ndarray

    @property
    def n_points(self) -> int:
        return int(self.residuals_px.shape[0])

    @property
    def inliers(self) -> np.ndarray:
        return self.weights > 0

    @property
    def n_outliers(self) -> int:
        return int(np.count_nonzero(~self.inliers))

    @property
    def norms_px(self) -> np.ndarray:
        return np.linalg.norm(self.residuals_px, axis=1)

    @property
    def rms_px(self) -> float:
        n = self.norms_px[self.inliers]
        return float(np.sqrt(np.mean(n**2))) if n.size else float("nan")

    @property
    def max_px(self) -> float:
        n = self.norms_px[self.inliers]
        return float(np.max(n)) if n.size else float("nan")

    @property
    def rms_all_px(self) -> float:
        return float(np.sqrt(np.mean(self.norms_px**2)))

    def summary(self) -> dict:
        """JSON-ready figures (no per-point arrays)."""
        return {
            "n_points": self.n_points,
            "n_outliers": self.n_outliers,
            "rms_px": self.rms_px,
            "max_px": self.max_px,
            "rms_all_px": self.rms_all_px,
        }
