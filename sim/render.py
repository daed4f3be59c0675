"""Synthetic camera images of a voxel volume, through any camera model.

A model deliberately different from the reconstruction's projector, so that no test reconstructs
with the operator that made its data (an "inverse crime"):

- the volume is resampled at ``supersample`` (default 2) times the grid's voxel density by trilinear
  interpolation (each sub-voxel carries ``1 / supersample^3`` of the interpolated value; the volume is
  extended by its edge values, so a flame that touches the grid boundary keeps its intensity);
- each sub-voxel centre is projected with ``camera.project`` (the camera's own model, not the
  rational form the projector uses);
- its intensity is spread on the sensor by a 2D Gaussian (``sigma_px``, 0.5 px default, thesis 2.1.4)
  integrated over each pixel (differences of erf, tabulated at 1/1024 px steps), truncated
  ``ceil(3 sigma)`` pixels either side of the nearest pixel;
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
import scipy.special

from reconstruction.camera import Camera
from reconstruction.grid import Grid

CHUNK_VOXELS = 1 << 18


LUT_STEPS = 1024  # sub-pixel positions tabulated per pixel (spread error < 1e-3 px)


def _gaussian_table(sigma_px: float, radius: int) -> np.ndarray:
    """``table[s, t]``: the integral of a unit Gaussian centred at ``s / LUT_STEPS - 0.5`` over pixel
    ``t - radius`` (``[t - radius - 0.5, t - radius + 0.5]``), by differences of erf.
    """
    centres = np.arange(LUT_STEPS + 1) / LUT_STEPS - 0.5
    edges = np.arange(-radius, radius + 2) - 0.5
    cdf = 0.5 * (1.0 + scipy.special.erf((edges[None, :] - centres[:, None]) / (np.sqrt(2.0) * sigma_px)))
    return np.ascontiguousarray(np.diff(cdf, axis=1))


@numba.njit(parallel=True, cache=True, fastmath=True)
def _splat(uv, values, table, radius, out):
    """Add Gaussian-spread ``values`` at ``uv`` (N, 2) to ``out`` (threads, rows, cols)."""
    n = uv.shape[0]
    rows, cols = out.shape[1], out.shape[2]
    steps = table.shape[0] - 1
    n_chunks = out.shape[0] * 8
    step = (n + n_chunks - 1) // n_chunks
    for chunk in numba.prange(n_chunks):
        img = out[numba.get_thread_id()]
        for p in range(chunk * step, min(n, (chunk + 1) * step)):
            value = values[p]
            u = uv[p, 0]
            v = uv[p, 1]
            if value == 0.0 or not (u > -radius and v > -radius and u < cols + radius and v < rows + radius):
                continue
            cu = math.floor(u + 0.5)
            cv = math.floor(v + 0.5)
            su = int((u - cu + 0.5) * steps + 0.5)
            sv = int((v - cv + 0.5) * steps + 0.5)
            c0 = int(cu) - radius
            r0 = int(cv) - radius
            for r in range(max(r0, 0), min(r0 + 2 * radius + 1, rows)):
                wr = table[sv, r - r0] * value
                for c in range(max(c0, 0), min(c0 + 2 * radius + 1, cols)):
                    img[r, c] += wr * table[su, c - c0]


def _samples(volume: np.ndarray, grid: Grid, supersample: int):
    """Yield (points_mm (N, 3), values (N,)) of the supersampled volume, chunk by chunk."""
    active = scipy.ndimage.binary_dilation(volume != 0, structure=np.ones((3, 3, 3), bool))
    idx = np.argwhere(active)
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    sub = np.stack(np.meshgrid(offsets, offsets, offsets, indexing="ij"), axis=-1).reshape(-1, 3)
    origin = np.asarray(grid.origin_mm)
    for start in range(0, len(idx), CHUNK_VOXELS):
        coords = (idx[start : start + CHUNK_VOXELS, None, :] + sub[None, :, :]).reshape(-1, 3)
        values = scipy.ndimage.map_coordinates(volume, coords.T, order=1, mode="nearest")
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
        raise ValueError(
            f"render needs sigma_px > 0 ({sigma_px}), supersample >= 1 ({supersample}), noise >= 0 ({noise})"
        )
    radius = int(math.ceil(3.0 * sigma_px))
    table = _gaussian_table(float(sigma_px), radius)
    threads = numba.get_num_threads()
    accumulators = [np.zeros((threads, *cam.image_shape), dtype=np.float64) for cam in cameras]
    for points, values in _samples(vol, grid, supersample):
        for cam, acc in zip(cameras, accumulators, strict=True):
            uv = np.ascontiguousarray(cam.project(points), dtype=np.float64)
            _splat(uv, values.astype(np.float64), table, radius, acc)
    images = [acc.sum(axis=0).astype(np.float32) for acc in accumulators]
    if noise > 0:
        rng = rng if rng is not None else np.random.default_rng()
        for img in images:
            img += rng.normal(0.0, noise * float(img.max()), img.shape).astype(np.float32)
    return images
