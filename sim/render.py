"""Synthetic camera images of a voxel volume, through any camera model.

A model deliberately different from the reconstruction's projector, so that no test reconstructs
with the operator that made its data (an "inverse crime"), and so that the projector's own model error
shows: the volume is taken as a continuous field (the trilinear interpolant of its voxel values) and each
pixel records the line integral of that field along its sub-pixel rays, the camera's own lines of sight
(:mod:`sim.line_integral`: rays marched through the field), then:

- the image is scaled by the object-space area of a pixel at the grid centre over the voxel volume, so a
  voxel at the grid centre deposits its value in total, as in the reconstruction's units, and one
  nearer the camera (larger magnification) more, by the square of the magnification ratio;
- blurred by a Gaussian point spread function of ``sigma_px`` (0.5 px default, thesis 2.1.4);
- optional additive Gaussian noise of standard deviation ``noise`` times the image's maximum.

Only the field's support (its non-zero voxels and their neighbours) is marched, so sparse flames
render fast.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.ndimage

from reconstruction.cameras.base import Camera
from reconstruction.grid import Grid
from sim.line_integral import auto_supersample, grid_centre_mm, line_integrals, pixel_area_mm2


def render(
    volume: np.ndarray,
    grid: Grid,
    cameras: Sequence[Camera],
    *,
    sigma_px: float = 0.5,
    supersample: int | None = None,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> list[np.ndarray]:
    """One float32 image (rows, cols) per camera of the emission ``volume`` on ``grid``.

    ``supersample``: sub-pixel rays per pixel along each image axis (default
    :func:`sim.line_integral.auto_supersample`: rays at most half a voxel apart).
    """
    vol = grid.check_volume(volume)
    if sigma_px <= 0 or (supersample is not None and supersample < 1) or noise < 0:
        raise ValueError(
            f"render needs sigma_px > 0 ({sigma_px}), supersample >= 1 ({supersample}), noise >= 0 ({noise})"
        )
    centre = grid_centre_mm(grid)
    images = []
    for cam in cameras:
        rays_per_axis = supersample or auto_supersample(cam, grid)
        integral = line_integrals(vol[None], grid, cam, supersample=rays_per_axis)[0, 0]
        scale = pixel_area_mm2(cam, centre) / grid.spacing_mm**3
        images.append(
            scipy.ndimage.gaussian_filter(integral * scale, sigma_px, mode="constant").astype(np.float32)
        )
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng()
        for img in images:
            img += rng.normal(0.0, noise * float(img.max()), img.shape).astype(np.float32)
    return images
