"""Synthetic images of a dot calibration plate seen through any camera model.

Each dot is a disc on its plate plane. The renderer samples every disc on a fine regular grid in the
plate plane, projects the samples with ``camera.project`` (so any model works: pinhole, polynomial, a
model through refracting glass) and bins them into pixels, each sample carrying the image area it
covers; a pixel's value is therefore the fraction of its area covered by the projected disc
(supersampled area coverage; each sample is spread bilinearly over its four nearest pixels, which
keeps dot centroids exact and adds a one-pixel triangle footprint, a minimal sensor blur). Optional
effects: defocus blur (one Gaussian sigma, or one per dot, e.g. growing with the dot's distance from the
focal plane), a multiplicative illumination field (uneven lighting), Gaussian noise, and occluded image
regions. Dots that project outside the image are lost, as on a real wide view (a dot wholly off the
image is not sampled at all).

This module deliberately knows nothing of the dot detector in ``reconstruction.calibration``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.ndimage import gaussian_filter

from reconstruction.calibration.plate import DualPlanePlate, PlatePlacement

BlurSpec = float | np.ndarray | Callable[[np.ndarray], np.ndarray]
BLUR_BIN_PX = 0.1  # dots whose blur sigmas differ by less than this are blurred together


def uneven_illumination(
    image_shape: Sequence[int], *, gradient: float = 0.5, angle_deg: float = 30.0, vignetting: float = 0.3
) -> np.ndarray:
    """A multiplicative lighting field: a linear ramp and a radial fall-off, mean about 1.

    ``gradient`` is the fractional brightness change across the image along ``angle_deg`` (0: left to
    right, 90: bottom to top); ``vignetting`` the fractional darkening at the corners.
    """
    rows, cols = (int(n) for n in image_shape)
    v, u = np.mgrid[0:rows, 0:cols].astype(np.float64)
    un, vn = (u - (cols - 1) / 2) / (cols / 2), -(v - (rows - 1) / 2) / (rows / 2)
    t = np.radians(angle_deg)
    ramp = 1.0 + 0.5 * gradient * (un * np.cos(t) + vn * np.sin(t)) / np.hypot(np.cos(t), np.sin(t))
    radial = 1.0 - vignetting * (un**2 + vn**2) / 2.0
    return ramp * radial


def defocus_sigma(
    camera_centre_mm: Sequence[float],
    focus_distance_mm: float,
    sigma_per_mm_px: float,
    sigma_in_focus_px: float = 0.0,
) -> Callable[[np.ndarray], np.ndarray]:
    """Blur sigma per dot growing linearly with its distance from the focal plane (a thin-lens estimate).

    The focal "plane" is the sphere of radius ``focus_distance_mm`` about the camera centre, which for a
    narrow field of view is the same thing.
    """
    centre = np.asarray(camera_centre_mm, dtype=np.float64)

    def sigma(points_mm: np.ndarray) -> np.ndarray:
        depth = np.linalg.norm(np.asarray(points_mm) - centre, axis=1)
        return sigma_in_focus_px + sigma_per_mm_px * np.abs(depth - focus_distance_mm)

    return sigma


def _jacobians(camera, centres_mm: np.ndarray, axes: np.ndarray, step_mm: float) -> np.ndarray:
    """d(u, v)/d(plate x, y) at each dot centre (N, 2, 2), by central differences."""
    cols = []
    for axis in axes:
        plus = camera.project(centres_mm + step_mm * axis)
        minus = camera.project(centres_mm - step_mm * axis)
        cols.append((plus - minus) / (2 * step_mm))
    return np.stack(cols, axis=2)


def _wholly_outside(centres_px: np.ndarray, radius_px: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """True for dots whose every sample lands off the image (they add nothing): the centre farther than
    twice the projected radius plus 2 px from the pixel centres (a sample reaches pixels within 1 px).
    A centre that does not project (NaN) is not ruled out."""
    reach = 2.0 * radius_px + 2.0
    u, v = centres_px[:, 0], centres_px[:, 1]
    return (u < -reach) | (u > cols - 1 + reach) | (v < -reach) | (v > rows - 1 + reach)


def _disc_template(radius_samples: float) -> np.ndarray:
    """Unit-disc sample offsets (M, 2) on a regular grid with ``radius_samples`` samples per radius."""
    n = max(int(np.ceil(radius_samples)), 1)
    g = (np.arange(-n, n + 1) + 0.0) / radius_samples
    gx, gy = np.meshgrid(g, g, indexing="ij")
    keep = gx**2 + gy**2 <= 1.0
    return np.stack([gx[keep], gy[keep]], axis=1)


def _splat_bilinear(uv: np.ndarray, weight: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Spread each weighted sample over its four nearest pixel centres (flattened image, rows * cols).

    Unlike binning to the nearest pixel, this keeps every dot's first moment exact on a regular sample
    grid (nearest-pixel binning biases it by up to half the sample spacing).
    """
    fu, fv = np.floor(uv[:, 0]), np.floor(uv[:, 1])
    du, dv = uv[:, 0] - fu, uv[:, 1] - fv
    iu, iv = fu.astype(np.int64), fv.astype(np.int64)
    out = np.zeros(rows * cols)
    for ou, ov, w in (
        (0, 0, (1 - du) * (1 - dv)),
        (1, 0, du * (1 - dv)),
        (0, 1, (1 - du) * dv),
        (1, 1, du * dv),
    ):
        cu, cv = iu + ou, iv + ov
        inside = (cu >= 0) & (cu < cols) & (cv >= 0) & (cv < rows)
        out += np.bincount(
            cv[inside] * cols + cu[inside], weights=(weight * w)[inside], minlength=rows * cols
        )
    return out


def plate_coverage(
    camera,
    plate: DualPlanePlate,
    placement: PlatePlacement | None = None,
    *,
    supersample: int = 5,
    blur_sigma_px: BlurSpec = 0.0,
) -> np.ndarray:
    """Per-pixel fraction (image_shape) of area covered by the projected dots, after defocus blur."""
    placement = placement or PlatePlacement()
    rows, cols = camera.image_shape
    dots = plate.dots(placement)
    axes = placement.rotation[:, :2].T  # plate x and y as global directions (2, 3)
    jac = _jacobians(camera, dots.world_mm, axes, 0.05 * plate.dot_diameter_mm)
    px_per_mm = np.linalg.norm(jac, ord=2, axis=(1, 2))
    h_mm = 1.0 / (supersample * float(px_per_mm.max()))  # sample spacing: <= 1/supersample px everywhere
    area_px = h_mm**2 * np.abs(np.linalg.det(jac))  # image area one sample covers, per dot
    seen = ~_wholly_outside(camera.project(dots.world_mm), 0.5 * dots.diameter_mm * px_per_mm, rows, cols)

    if callable(blur_sigma_px):
        sigmas = np.asarray(blur_sigma_px(dots.world_mm), dtype=np.float64)
    else:
        sigmas = np.broadcast_to(np.asarray(blur_sigma_px, dtype=np.float64), (len(dots),))
    if sigmas.shape != (len(dots),) or np.any(sigmas < 0) or not np.all(np.isfinite(sigmas)):
        raise ValueError(f"blur_sigma_px must give one finite sigma >= 0 per dot ({len(dots)})")
    blur_bin = np.round(sigmas / BLUR_BIN_PX).astype(int)

    coverage = np.zeros(rows * cols)
    for diameter in np.unique(dots.diameter_mm):
        template = _disc_template(0.5 * diameter / h_mm) * (0.5 * diameter)  # (M, 2) mm in the plate plane
        for b in np.unique(blur_bin[dots.diameter_mm == diameter]):
            pick = np.flatnonzero((dots.diameter_mm == diameter) & (blur_bin == b) & seen)
            if pick.size == 0:
                continue
            samples = dots.world_mm[pick, None, :] + template @ axes  # (n, M, 3)
            uv = camera.project(samples.reshape(-1, 3))
            weight = np.repeat(area_px[pick], template.shape[0])
            layer = _splat_bilinear(uv, weight, rows, cols)
            if b > 0:
                layer = gaussian_filter(layer.reshape(rows, cols), b * BLUR_BIN_PX, mode="constant").ravel()
            coverage += layer
    return np.clip(coverage.reshape(rows, cols), 0.0, 1.0)


def render_plate(
    camera,
    plate: DualPlanePlate,
    placement: PlatePlacement | None = None,
    *,
    dot_level: float | None = None,
    plate_level: float | None = None,
    supersample: int = 5,
    blur_sigma_px: BlurSpec = 0.0,
    illumination: np.ndarray | None = None,
    noise_std: float = 0.0,
    occlude_px: Sequence[tuple[int, int, int, int]] = (),
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """A calibration image (float, ``camera.image_shape``) of ``plate`` at ``placement``.

    ``dot_level`` / ``plate_level``: counts of a dot and of the bare plate (defaults 200 / 20 for bright
    dots, swapped for dark dots). ``blur_sigma_px``: Gaussian defocus sigma, one value, one per dot, or a
    function of the dots' global positions (see :func:`defocus_sigma`). ``illumination``: a
    multiplicative field (see :func:`uneven_illumination`). ``noise_std``: Gaussian noise, counts.
    ``occlude_px``: image boxes ``(row0, row1, col0, col1)`` hidden behind something at plate level.
    """
    bright, dark = (200.0, 20.0) if plate.dots_bright else (20.0, 200.0)
    dot_level = bright if dot_level is None else float(dot_level)
    plate_level = dark if plate_level is None else float(plate_level)
    coverage = plate_coverage(camera, plate, placement, supersample=supersample, blur_sigma_px=blur_sigma_px)
    for r0, r1, c0, c1 in occlude_px:
        coverage[r0:r1, c0:c1] = 0.0
    image = plate_level + (dot_level - plate_level) * coverage
    if illumination is not None:
        if np.shape(illumination) != image.shape:
            raise ValueError(f"illumination must have the image's shape {image.shape}")
        image = image * illumination
    if noise_std > 0:
        rng = rng if rng is not None else np.random.default_rng()
        image = image + rng.normal(0.0, noise_std, image.shape)
    return image
