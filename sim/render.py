"""Synthetic camera images of a voxel volume, through any camera model.

A model deliberately different from the reconstruction's projector, so that no test reconstructs
with the operator that made its data (an "inverse crime"):

- the volume is resampled at ``supersample`` (default 2) times the grid's voxel density by trilinear
  interpolation (each sub-voxel carries ``1 / supersample^3`` of the interpolated value);
- each sub-voxel centre is projected with ``camera.project`` (the camera's own model, not the
  rational form the projector uses);
- its intensity is spread on the sensor by a 2D Gaussian (``sigma_px``, 0.5 px default, thesis 2.1.4)
  integrated exactly over each pixel (differences of erf), truncated at 3 sigma + 1 px;
- optional additive Gaussian noise of standard deviation ``noise`` times the image's maximum.

Only voxels that are non-zero, or neighbour a non-zero voxel, produce samples, so sparse flames render
fast even on the experiment's 41-million-voxel grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np
import scipy.ndimage

from reconstruction.camera import Camera
from reconstruction.grid import Grid

CHUNK_VOXELS = 1 << 18


@numba.njit(parallel=True, cache=True, fastmath=True)
def _splat(uv, values, sigma_px, radius, out):
    """Add Gaussian-spread ``values`` at ``uv`` (N, 2) to ``out`` (threads, rows, cols)."""
    n = uv.shape[0]
    rows, cols = out.shape[1], out.shape[2]
    k = 1.0 / (math.sqrt(2.0) * sigma_px)
    n_chunks = out.shape[0] * 8
    step = (n + n_chunks - 1) // n_chunks
    for chunk in numba.prange(n_chunks):
        img = out[numba.get_thread_id()]
        for p in range(chunk * step, min(n, (chunk + 1) * step)):
            value = values[p]
            if value == 0.0:
                continue
            u = uv[p, 0]
            v = uv[p, 1]
            if not (u > -radius and v > -radius and u < cols + radius and v < rows + radius):
                continue
            cu = int(math.floor(u + 0.5))
            cv = int(math.floor(v + 0.5))
            for r in range(max(cv - radius, 0), min(cv + radius + 1, rows)):
                wr = 0.5 * (math.erf((r + 0.5 - v) * k) - math.erf((r - 0.5 - v) * k)) * value
                for c in range(max(cu - radius, 0), min(cu + radius + 1, cols)):
                    img[r, c] += wr * 0.5 * (math.erf((c + 0.5 - u) * k) - math.erf((c - 0.5 - u) * k))


def _samples(volume: np.ndarray, grid: Grid, supersample: int):
    """Yield (points_mm (N, 3), values (N,)) of the supersampled volume, chunk by chunk."""
    active = scipy.ndimage.binary_dilation(volume != 0, structure=np.ones((3, 3, 3), bool))
    idx = np.argwhere(active)
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    sub = np.stack(np.meshgrid(offsets, offsets, offsets, indexing="ij"), axis=-1).reshape(-1, 3)
    origin = np.asarray(grid.origin_mm)
    for start in range(0, len(idx), CHUNK_VOXELS):
        coords = (idx[start : start + CHUNK_VOXELS, None, :] + sub[None, :, :]).reshape(-1, 3)
        values = scipy.ndimage.map_coordinates(volume, coords.T, order=1, mode="constant", cval=0.0)
        keep = values > 0
        points = origin + (coords[keep] + 0.5) * grid.spacing_mm
        yield points, values[keep] / supersample**3


def render(
    volume: np.ndarray,
    grid: Grid,
    cameras: Sequence[Camera],
    *,
    sigma_px: float = 0.5,
    supersample: int = 2,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> list[np.ndarray]:
    """One float32 image (rows, cols) per camera of the emission ``volume`` on ``grid``."""
    vol = grid.check_volume(volume)
    if sigma_px <= 0 or supersample < 1 or noise < 0:
        raise ValueError(f"render: sigma_px={sigma_px} > 0, supersample={supersample} >= 1, noise={noise} >= 0")
    radius = int(math.ceil(3.0 * sigma_px)) + 1
    threads = numba.get_num_threads()
    accumulators = [np.zeros((threads, *cam.image_shape), dtype=np.float64) for cam in cameras]
    for points, values in _samples(vol, grid, supersample):
        for cam, acc in zip(cameras, accumulators, strict=True):
            uv = np.ascontiguousarray(cam.project(points), dtype=np.float64)
            _splat(uv, values.astype(np.float64), float(sigma_px), radius, acc)
    images = [acc.sum(axis=0).astype(np.float32) for acc in accumulators]
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng()
        for img in images:
            img += rng.normal(0.0, noise * float(img.max()), img.shape).astype(np.float32)
    return images
