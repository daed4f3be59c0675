"""Depth of field from calibration images (thesis 6.2.3): a blur estimate per dot, and a verdict.

Measure (our choice, documented in docs/calibration-diagnostics.md): the **edge-spread sigma** of each
detected dot. A dot is a disc of contrast ``C`` over its background; defocus convolves its edge with a
Gaussian of sigma ``s``, so the steepest intensity gradient across the edge is ``C / (sqrt(2 pi) s)``.
From a dot's patch, lightly smoothed (Gaussian ``SMOOTH_PX``) against pixel noise, ``C`` is the peak
above the patch's background (20th percentile) and the gradient is the largest Sobel magnitude, so
``s = sqrt((C / (sqrt(2 pi) g))^2 - SMOOTH_PX^2 - PIXEL_VAR)`` in pixels (``PIXEL_VAR`` = 1/12 px^2 of
the pixel footprint). It has units, so a threshold means something: a dot whose sigma exceeds
``MAX_SIGMA_FRACTION`` of the distance to its nearest neighbour starts to merge with it, which is when
detection and identification fail. We preferred it to De & Masilamani's (2013) frequency-domain measure
(the share of Fourier coefficients above max/1000), which the thesis tried: on a dot patch that share is
dominated by the pixel noise and has no physical scale.

Range: the edge model holds while the blur is smaller than the dot's (foreshortened) radius; beyond it
the estimate saturates near the radius (measured on rendered plates: 1.2, 2.1, 2.8, 3.2, 3.6 px for true
sigmas 1, 2, 3, 4, 6 px on 12 px dots; a sharp dot reads about 0.7 px, the renderer's pixel footprint).

A **view is predicted to fail** when fewer than ``MIN_SHARP_DOTS`` dots are sharp, or the sharp dots
cover less than ``MIN_SHARP_FRACTION`` of the detected ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter, sobel
from scipy.spatial import cKDTree

from analysis.dots import DetectedDots, detect_dots
from reconstruction.cameras.errors import CalibrationError

SMOOTH_PX = 0.7
PIXEL_VAR = 1.0 / 12.0
MAX_SIGMA_FRACTION = 0.2
MIN_SHARP_DOTS = 20  # 10 per plane: what a 3D calibration needs
MIN_SHARP_FRACTION = 0.5


@dataclass(frozen=True)
class SharpnessMap:
    centres_px: np.ndarray  # (K, 2)
    sigma_px: np.ndarray  # (K,) edge-spread sigma
    spacing_px: np.ndarray  # (K,) distance to the nearest detected dot
    minor_std_px: np.ndarray  # (K,) the dot's intensity spread across its narrowest axis
    image_name: str = "image"

    @property
    def blur_ratio(self) -> np.ndarray:
        """Edge-spread sigma over the dot's minor spread: 0 for a sharp disc, towards 1 when the blur
        hides the disc (the dot has become a Gaussian blob of the blur's size)."""
        return self.sigma_px / self.minor_std_px

    @property
    def sharp(self) -> np.ndarray:
        return self.sigma_px <= MAX_SIGMA_FRACTION * self.spacing_px

    @property
    def predicted_to_fail(self) -> bool:
        n = int(np.count_nonzero(self.sharp))
        return n < MIN_SHARP_DOTS or n < MIN_SHARP_FRACTION * len(self.sigma_px)

    def summary(self) -> dict:
        return {
            "image": self.image_name,
            "dots": int(len(self.sigma_px)),
            "sharp_dots": int(np.count_nonzero(self.sharp)),
            "sigma_px_median": float(np.median(self.sigma_px)) if len(self.sigma_px) else float("nan"),
            "sigma_px_max": float(np.max(self.sigma_px)) if len(self.sigma_px) else float("nan"),
            "predicted_to_fail": self.predicted_to_fail,
        }


def edge_sigma_px(image: np.ndarray, dots: DetectedDots, *, dots_bright: bool = True) -> np.ndarray:
    """Edge-spread sigma (px) of every detected dot (see the module docstring)."""
    img = np.asarray(image, dtype=np.float64)
    if not dots_bright:
        img = img.max() - img
    smooth = gaussian_filter(img, SMOOTH_PX)
    grad = np.hypot(sobel(smooth, axis=0), sobel(smooth, axis=1)) / 8.0  # Sobel's gain is 8
    spacing = cKDTree(dots.centres_px).query(dots.centres_px, k=2)[0][:, 1]
    out = np.empty(len(dots))
    rows, cols = img.shape
    for k, ((u, v), d) in enumerate(zip(dots.centres_px, spacing, strict=True)):
        r = max(int(np.ceil(0.5 * d)), 3)
        r0, r1 = max(int(v) - r, 0), min(int(v) + r + 1, rows)
        c0, c1 = max(int(u) - r, 0), min(int(u) + r + 1, cols)
        patch, gpatch = smooth[r0:r1, c0:c1], grad[r0:r1, c0:c1]
        contrast = patch.max() - np.percentile(patch, 20)
        g = gpatch.max()
        s2 = (contrast / (np.sqrt(2 * np.pi) * g)) ** 2 - SMOOTH_PX**2 - PIXEL_VAR if g > 0 else np.inf
        out[k] = np.sqrt(max(s2, 0.0))
    return out


def sharpness_map(image: np.ndarray, *, dots_bright: bool = True, name: str = "image") -> SharpnessMap:
    """Detect the dots of a calibration image and estimate each one's blur."""
    dots = detect_dots(image, dots_bright=dots_bright, view=name)
    if len(dots) < 2:
        raise CalibrationError(f"image {name!r}: found {len(dots)} dots, the blur map needs at least 2")
    spacing = cKDTree(dots.centres_px).query(dots.centres_px, k=2)[0][:, 1]
    minor = np.sqrt(np.clip(np.linalg.eigvalsh(dots.covariance_px2)[:, 0], 1e-12, None))
    sigma = edge_sigma_px(image, dots, dots_bright=dots_bright)
    return SharpnessMap(dots.centres_px, sigma, spacing, minor, name)
