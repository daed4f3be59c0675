"""Find calibration dots in an image: OpenCV blob detection, then a sub-pixel centre for each dot.

Steps (docs/calibration.md explains the choices):

1. Flatten the lighting: the plate background is estimated by a grey-level morphological opening with a
   square larger than any dot and subtracted (top-hat); the top-hat is divided by a smooth envelope of the
   local dot brightness, so dots in a dim corner look like dots in the centre. Noise is estimated from
   pixel differences and keeps empty regions from being amplified.
2. ``cv2.SimpleBlobDetector`` on a lightly smoothed copy finds the dots (area, circularity, inertia
   and convexity filters tolerant enough for blurred, foreshortened ellipses).
3. OpenCV's blob centre is the mean of the centroids of *binarised* contours at several thresholds: it
   is biased where the lighting or the blur is uneven across a dot and quantised by the thresholds.
   Each centre is refined by an intensity-weighted centroid of the flat-fielded top-hat image (so a
   lighting gradient across a dot does not pull its centroid) in a disc around the dot, with the
   local residual background and a small threshold subtracted, re-centred until it stops moving.
   Pixels nearer another dot are excluded; dots whose centroid disc leaves the image are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from analysis.errors import SignalInputError


class DotImageError(SignalInputError):
    """A dot-plate image that cannot be searched for dots (not 2D, NaN or infinite pixels)."""


BACKGROUND_PERCENTILE = 20  # of a dot's cell: its dark gaps to the neighbours
WINDOW_GROUP_PX = 4  # dots whose window half-sizes round up to the same multiple of this share a pass


@dataclass(frozen=True)
class DetectorSettings:
    """Tuning of :func:`detect_dots` (sizes in px of the image)."""

    min_diameter_px: float = 2.5
    max_diameter_px: float = 60.0
    min_circularity: float = 0.3
    min_inertia_ratio: float = 0.03
    min_convexity: float = 0.7
    smoothing_sigma_px: float = 1.0  # for blob finding only; centres come from the unsmoothed image
    window_scale: float = 0.75  # centroid disc radius = window_scale * blob diameter + window_margin_px
    window_margin_px: float = 2.0
    threshold_fraction: float = 0.1  # of the dot's peak, subtracted before the centroid
    refine_iterations: int = 4


@dataclass(frozen=True)
class DetectedDots:
    """Dots found in one image. Centres are ``(u, v)`` px (pixel centres at integers)."""

    centres_px: np.ndarray  # (N, 2) refined centres
    blob_centres_px: np.ndarray  # (N, 2) OpenCV's centres, kept to show the refinement's effect
    diameters_px: np.ndarray  # (N,) blob diameters
    mass: np.ndarray  # (N,) integrated background-free intensity (compare dot sizes locally)
    peak: np.ndarray  # (N,) background-free peak intensity
    covariance_px2: np.ndarray  # (N, 2, 2) intensity-weighted second moments about the centre (shape, blur)
    image_shape: tuple[int, int]

    def __len__(self) -> int:
        return int(self.centres_px.shape[0])


def _noise_sigma(image: np.ndarray) -> float:
    """Gaussian noise sigma from the median absolute horizontal pixel difference (robust to edges)."""
    d = np.diff(image, axis=1).ravel()
    return float(np.median(np.abs(d - np.median(d))) / 0.6745 / np.sqrt(2.0))


def _square(side_px: float) -> np.ndarray:
    """A square structuring element (OpenCV erodes and dilates by squares in constant time per pixel)."""
    n = int(2 * np.ceil(side_px / 2) + 1)
    return cv2.getStructuringElement(cv2.MORPH_RECT, (n, n))


def flatten_background(image: np.ndarray, max_diameter_px: float) -> tuple[np.ndarray, float]:
    """(flat-fielded top-hat, noise sigma) of an image with bright dots: background 0, dot plateaus ~1."""
    img = np.asarray(image, dtype=np.float32)
    size = 1.3 * max_diameter_px + 2
    background = cv2.morphologyEx(img, cv2.MORPH_OPEN, _square(size))
    background = cv2.GaussianBlur(background, (0, 0), size / 4)
    tophat = img - background
    noise = _noise_sigma(img)
    envelope = cv2.GaussianBlur(cv2.dilate(tophat, _square(2 * size)), (0, 0), size / 2)
    floor = max(8.0 * noise, 1e-6 * float(np.max(np.abs(tophat))), 1e-12)
    return tophat / np.maximum(envelope, floor), noise


def _blob_detector(settings: DetectorSettings) -> cv2.SimpleBlobDetector:
    p = cv2.SimpleBlobDetector_Params()
    p.minThreshold, p.maxThreshold, p.thresholdStep = 40, 200, 20
    p.minRepeatability = 2
    p.minDistBetweenBlobs = max(1.0, 0.5 * settings.min_diameter_px)
    p.filterByColor, p.blobColor = True, 255
    p.filterByArea = True
    p.minArea = float(np.pi / 4 * settings.min_diameter_px**2)
    p.maxArea = float(np.pi / 4 * settings.max_diameter_px**2)
    p.filterByCircularity, p.minCircularity = True, settings.min_circularity
    p.filterByInertia, p.minInertiaRatio = True, settings.min_inertia_ratio
    p.filterByConvexity, p.minConvexity = True, settings.min_convexity
    return cv2.SimpleBlobDetector_create(p)


def _refine(
    flat: np.ndarray, start: np.ndarray, radii: np.ndarray, settings: DetectorSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Intensity-weighted centroids of all dots; returns (centres, mass, peak, covariance, ok).

    Each dot's centroid disc has radius ``radii[k]``; its local residual background is a low percentile
    of its cell (the window out to 1.6 radii, without the pixels nearer a neighbouring dot, which are
    excluded from the centroid too; on a dense lattice the cell is smaller than the window). A dot is
    dropped if its centroid disc leaves the image. Dots are processed in groups of similar window size,
    all dots of a group at once.
    """
    n = start.shape[0]
    near = cKDTree(start).query(start, k=min(9, n))[1][:, 1:] if n > 1 else np.zeros((n, 0), dtype=np.int64)
    half = np.ceil(1.6 * radii).astype(np.int64) + 1
    group = np.ceil(half / WINDOW_GROUP_PX).astype(np.int64)
    centres = start.copy()
    out = (np.zeros(n), np.zeros(n), np.zeros((n, 2, 2)), np.ones(n, dtype=bool))
    for g in np.unique(group):
        idx = np.flatnonzero(group == g)
        c, mass, peak, cov, ok = _refine_group(
            flat, centres, idx, near[idx], radii[idx], int(g) * WINDOW_GROUP_PX, settings
        )
        centres[idx] = c
        for arr, val in zip(out, (mass, peak, cov, ok), strict=True):
            arr[idx] = val
    return (centres, *out)


def _refine_group(
    flat: np.ndarray,
    all_centres: np.ndarray,
    idx: np.ndarray,
    near: np.ndarray,
    radii: np.ndarray,
    half: int,
    settings: DetectorSettings,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rows, cols = flat.shape
    n = idx.size
    outer = 1.6 * radii
    offsets = np.arange(-half, half + 1)
    centres = all_centres[idx].copy()
    ok = np.ones(n, dtype=bool)
    mass, peak, cov = np.zeros(n), np.zeros(n), np.zeros((n, 2, 2))
    for _ in range(settings.refine_iterations):
        ok &= (centres[:, 0] - radii >= 0) & (centres[:, 0] + radii <= cols - 1)
        ok &= (centres[:, 1] - radii >= 0) & (centres[:, 1] + radii <= rows - 1)
        base = np.rint(centres).astype(np.int64)  # (n, 2) window centre pixel (u, v)
        uu = base[:, 0, None, None] + offsets[None, None, :]  # (n, 1, W)
        vv = base[:, 1, None, None] + offsets[None, :, None]  # (n, W, 1)
        valid = (uu >= 0) & (uu < cols) & (vv >= 0) & (vv < rows)
        patch = flat[np.clip(vv, 0, rows - 1), np.clip(uu, 0, cols - 1)].astype(np.float64)  # (n, W, W)
        d2 = (uu - centres[:, 0, None, None]) ** 2 + (vv - centres[:, 1, None, None]) ** 2
        own = valid.copy()
        for j in range(near.shape[1]):
            other = all_centres[near[:, j]]
            own &= d2 <= (uu - other[:, 0, None, None]) ** 2 + (vv - other[:, 1, None, None]) ** 2
        inner = own & (d2 <= (radii**2)[:, None, None])
        cell = own & (d2 <= (outer**2)[:, None, None])
        n_cell = cell.reshape(n, -1).sum(axis=1)
        enough = (n_cell >= 8) & (inner.reshape(n, -1).sum(axis=1) >= 3)
        ok &= enough
        cell_values = np.sort(np.where(cell, patch, np.inf).reshape(n, -1), axis=1)
        rank = np.maximum(np.floor(BACKGROUND_PERCENTILE / 100 * (n_cell - 1)).astype(np.int64), 0)
        background = np.where(enough, cell_values[np.arange(n), rank], 0.0)
        signal = patch - background[:, None, None]
        top = np.where(inner, signal, -np.inf).reshape(n, -1).max(axis=1)
        w = np.where(inner, np.maximum(signal - settings.threshold_fraction * top[:, None, None], 0.0), 0.0)
        total = w.sum(axis=(1, 2))
        ok &= (top > 0) & (total > 0)
        total = np.where(total > 0, total, 1.0)
        new = np.stack([(w * uu).sum(axis=(1, 2)) / total, (w * vv).sum(axis=(1, 2)) / total], axis=1)
        moved = np.hypot(*(new - centres).T)
        centres = np.where(ok[:, None], new, centres)
        all_centres[idx] = centres  # neighbours in later groups see the refined centres
        mass = np.where(inner, np.maximum(signal, 0.0), 0.0).sum(axis=(1, 2))
        peak = top
        eu, ev = uu - new[:, 0, None, None], vv - new[:, 1, None, None]
        suu, svv, suv = ((w * a * b).sum(axis=(1, 2)) / total for a, b in ((eu, eu), (ev, ev), (eu, ev)))
        cov = np.stack([np.stack([suu, suv], -1), np.stack([suv, svv], -1)], -2)
        if np.all(moved[ok] < 1e-3):
            break
    return centres, mass, peak, cov, ok


def detect_dots(
    image: np.ndarray,
    *,
    dots_bright: bool = True,
    settings: DetectorSettings | None = None,
    view: str = "image",
) -> DetectedDots:
    """All dots in a (mean) calibration image (2D array, any numeric type).

    ``dots_bright``: white dots on a dark plate (else the image is inverted first). Raises
    :class:`DotImageError` naming ``view`` if the image is unusable.
    """
    settings = settings or DetectorSettings()
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2 or min(img.shape) < 8:
        raise DotImageError(f"view {view!r}: a calibration image must be 2D (rows, cols), got {img.shape}")
    if not np.all(np.isfinite(img)):
        raise DotImageError(f"view {view!r}: the calibration image contains NaN or infinite pixels")
    if not dots_bright:
        img = img.max() - img
    flat, _ = flatten_background(img, settings.max_diameter_px)
    normalised = np.clip(flat, 0.0, 1.0)
    smooth = (
        cv2.GaussianBlur(normalised, (0, 0), settings.smoothing_sigma_px)
        if settings.smoothing_sigma_px
        else normalised
    )
    keypoints = _blob_detector(settings).detect(np.round(smooth * 255).astype(np.uint8))
    empty = np.zeros((0, 2))
    if not keypoints:
        return DetectedDots(
            empty, empty, np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 2, 2)), img.shape
        )
    blob = np.array([k.pt for k in keypoints], dtype=np.float64)
    diameters = np.array([k.size for k in keypoints], dtype=np.float64)
    radii = settings.window_scale * diameters + settings.window_margin_px
    centres, mass, peak, cov, ok = _refine(flat, blob.copy(), radii, settings)
    return DetectedDots(centres[ok], blob[ok], diameters[ok], mass[ok], peak[ok], cov[ok], img.shape)
