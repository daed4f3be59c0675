"""The simulated camera's flame images: seconds per view of the ray-marched basis images.

``sim.flame_camera.render_basis`` for the served rig's set-up (the V-flame's five basis fields on a
2 voxel/mm grid over ``FLAME_BOX_MM``, a 640 x 400 view through the enclosure, depth blur on), at two
view angles, after one warm-up render (numba compiles on the first). Baseline in the same run: a plain
voxel splat of the same fields (each non-zero voxel centre projected through the same tabulated camera
and added to its nearest pixel with ``np.bincount``, no blur), the cheapest image a voxel model gives.
Prints the seconds per view, the ratio to the baseline and the load average.

Run: ``python benchmarks/bench_sim_render.py`` (about half a minute on the 2-core machine).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from foundation.config import default_sim_rig  # noqa: E402
from reconstruction.grid import Grid  # noqa: E402
from sim.flame import VFlame  # noqa: E402
from sim.flame_camera import FLAME_BOX_MM, render_basis, tabulated, view_camera  # noqa: E402

SHAPE = (400, 640)
ANGLES_DEG = (0.0, 40.0)


def splat(basis: np.ndarray, grid: Grid, camera) -> np.ndarray:
    """Nearest-pixel splat of the non-zero voxels of every basis field (the baseline)."""
    idx = np.argwhere(basis[0] != 0)
    points = np.asarray(grid.origin_mm) + (idx + 0.5) * grid.spacing_mm
    uv = np.rint(camera.project(points)).astype(np.int64)
    rows, cols = camera.image_shape
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < cols) & (uv[:, 1] >= 0) & (uv[:, 1] < rows)
    pixel = uv[inside, 1] * cols + uv[inside, 0]
    values = basis[:, idx[inside, 0], idx[inside, 1], idx[inside, 2]]
    images = np.stack([np.bincount(pixel, v, rows * cols).reshape(rows, cols) for v in values])
    return images * grid.spacing_mm**3  # emission x mm^3 per pixel, as render_basis


def main() -> None:
    rig = default_sim_rig()
    grid = Grid(*FLAME_BOX_MM, voxels_per_mm=2.0)
    basis = VFlame().basis(grid, 955.0)
    print(f"load average before: {Path('/proc/loadavg').read_text().split()[:3]}")
    render_basis(basis, grid, tabulated(view_camera(rig, 0.0, (40, 64))))  # compile
    for angle in ANGLES_DEG:
        camera = tabulated(view_camera(rig, angle, SHAPE))
        t0 = time.perf_counter()
        images = render_basis(basis, grid, camera)
        marched = time.perf_counter() - t0
        t0 = time.perf_counter()
        splatted = splat(basis, grid, camera)
        baseline = time.perf_counter() - t0
        ratio = float(images[0].sum() / splatted[0].sum())
        print(
            f"view {angle:+5.1f} deg {SHAPE[1]}x{SHAPE[0]}: ray-marched {marched:.2f} s, voxel splat "
            f"{baseline:.2f} s ({marched / baseline:.1f}x); image totals marched / splat {ratio:.4f}"
        )
    print(f"load average after: {Path('/proc/loadavg').read_text().split()[:3]}")


if __name__ == "__main__":
    main()
