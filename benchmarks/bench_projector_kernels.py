"""Projector kernels against plain baselines written here and run in the same process.

(a) small problem, 2.6 M voxels (128 x 160 x 128), 13 views of 200 x 200 px, 5 block-MART iterations:
    the project against a plain numpy view-block MART (bilinear splat with ``np.bincount``, bilinear
    gather by fancy indexing). Target: >= 8x.
(b) dense work, 10 M voxels (216^3), 13 views of 640 x 400 px, all pixels positive, 5 block-MART
    iterations: the project against a plain numba voxel-driven kernel (prange over voxels, pinhole
    3 x 4 matrix, bilinear splat into per-thread images, bilinear gather). Target: >= 1.5x.
(c) thread crossover: forward projection of small volumes on one thread and on all, to place
    ``reconstruction.projectors.matrix_free.SERIAL_BELOW_VOXEL_VIEWS``.
(d) experiment scale, 41 M voxels (320 x 400 x 320), 13 views of 640 x 400 px, all pixels positive
    (a conical flame's projections plus a floor of 1e-3 of the peak, as after the pre-processing
    chain's epsilon floor): MFG + 5 MART wall time and peak memory, in a subprocess that loads the
    images (made by another: sampling the phantom on 41 M voxels alone peaks at 5.6 GB). Targets: < 20 s
    on two cores, < 2 GB. With ``--skip-below S`` also with reconstruct's explicit rule (first-guess
    voxels below S times its maximum start at zero and are skipped), and (e) the rule's effect on Q
    on the reference phantom (target <= 0.001).

The optics are the experiment's (84 mm lens, 20 um pixels, 600 mm: voxels of 0.125 mm are 0.875 px).
Times are wall-clock; on a shared machine only the ratios (same run) are meaningful, so the load
average is printed with them. Run: ``python benchmarks/bench_projector_kernels.py [--skip-full]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.memory import peak_memory_mb  # noqa: E402
from reconstruction import ConicalSheetPhantom, Grid, PinholeCamera, Projector  # noqa: E402
from reconstruction.algorithms.first_guess import mfg, skip_faint  # noqa: E402
from reconstruction.algorithms.mart import log_ratio, mart_sweep  # noqa: E402
from reconstruction.projectors import kernels as K  # noqa: E402

ITERATIONS = 5
N_VIEWS = 13


def cameras(image_shape: tuple[int, int]) -> list[PinholeCamera]:
    return [
        PinholeCamera.look_at(
            (600 * np.sin(t), 0.0, 600 * np.cos(t)),
            (0.0, 0.0, 0.0),
            focal_length_mm=84.0,
            pixel_pitch_mm=0.02,
            image_shape=image_shape,
        )
        for t in np.radians(np.linspace(-60, 60, N_VIEWS))
    ]


def dense_images(projector: Projector, grid: Grid) -> np.ndarray:
    """Projections of a conical flame filling the grid, floored at 1e-3 of their peak (all positive)."""
    lo, hi = np.asarray(grid.origin_mm), np.asarray(grid.origin_mm) + np.asarray(grid.shape) * grid.spacing_mm
    size = hi - lo
    phantom = ConicalSheetPhantom(
        base_radius_mm=0.12 * size[0],
        half_angle_deg=17.0,
        thickness_mm=0.05 * size[0],
        length_mm=0.8 * size[1],
        base_mm=(0.0, lo[1] + 0.1 * size[1], 0.0),
        axis_clear_mm=0.04 * size[0],
    )
    stack = projector.forward_stack(phantom.sample(grid))
    return np.maximum(stack, 1e-3 * stack.max()) * projector.valid


# ------------------------------------------------------------------------------- baseline (a): numpy
def numpy_bilinear(cam: PinholeCamera, grid: Grid):
    """Flat pixel indices (4, N) and bilinear weights (4, N) of every voxel centre (outside: weight 0)."""
    x, y, z = (a.ravel() for a in grid.centres_mm())
    uv = cam.project(np.stack([x, y, z], axis=1))
    rows, cols = cam.image_shape
    c0, r0 = np.floor(uv[:, 0]), np.floor(uv[:, 1])
    a, b = uv[:, 0] - c0, uv[:, 1] - r0
    inside = (c0 >= 0) & (r0 >= 0) & (c0 + 1 < cols) & (r0 + 1 < rows)
    c0 = np.where(inside, c0, 0).astype(np.int64)
    r0 = np.where(inside, r0, 0).astype(np.int64)
    idx = np.stack([r0 * cols + c0, r0 * cols + c0 + 1, (r0 + 1) * cols + c0, (r0 + 1) * cols + c0 + 1])
    w = np.stack([(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b]) * inside
    return idx, w.astype(np.float32)


def numpy_mart(cams, grid, images, volume):
    """Block MART, one view at a time, weights recomputed per view (a 13-view table would not fit)."""
    e = volume.ravel().copy()
    for _ in range(ITERATIONS):
        for v, cam in enumerate(cams):
            rows, cols = cam.image_shape
            idx, w = numpy_bilinear(cam, grid)
            p = np.bincount(idx.ravel(), (w * e).ravel(), minlength=rows * cols)
            measured = images[v, :rows, :cols].ravel()
            corr = log_ratio(measured, p.astype(np.float32), np.ones(rows * cols, bool))
            e *= np.exp((w * corr[idx]).sum(axis=0))
    return e.reshape(grid.shape)


# ------------------------------------------------------------------------------- baseline (b): numba
@numba.njit(inline="always", fastmath=True, cache=True)
def _bilinear_tap(m, x, y, z, rows, cols):
    """Pinhole projection of ``(x, y, z)``: inside?, first pixel (r0, c0) and fractions (a, b)."""
    w = m[2, 0] * x + m[2, 1] * y + m[2, 2] * z + m[2, 3]
    u = (m[0, 0] * x + m[0, 1] * y + m[0, 2] * z + m[0, 3]) / w
    v = (m[1, 0] * x + m[1, 1] * y + m[1, 2] * z + m[1, 3]) / w
    c0 = int(np.floor(u))
    r0 = int(np.floor(v))
    inside = c0 >= 0 and r0 >= 0 and c0 + 1 < cols and r0 + 1 < rows
    return inside, r0, c0, u - c0, v - r0


@numba.njit(parallel=True, fastmath=True, cache=True)
def naive_forward(vol, m, x0, y0, z0, h, out):
    nx, ny, nz = vol.shape
    rows, cols = out.shape[1], out.shape[2]
    for ix in numba.prange(nx):
        img = out[numba.get_thread_id()]
        x = x0 + ix * h
        for iy in range(ny):
            y = y0 + iy * h
            for iz in range(nz):
                inside, r0, c0, a, b = _bilinear_tap(m, x, y, z0 + iz * h, rows, cols)
                if not inside:
                    continue
                e = vol[ix, iy, iz]
                img[r0, c0] += e * (1 - a) * (1 - b)
                img[r0, c0 + 1] += e * a * (1 - b)
                img[r0 + 1, c0] += e * (1 - a) * b
                img[r0 + 1, c0 + 1] += e * a * b


@numba.njit(parallel=True, fastmath=True, cache=True)
def naive_mart_update(vol, m, x0, y0, z0, h, corr):
    nx, ny, nz = vol.shape
    rows, cols = corr.shape
    for ix in numba.prange(nx):
        x = x0 + ix * h
        for iy in range(ny):
            y = y0 + iy * h
            for iz in range(nz):
                inside, r0, c0, a, b = _bilinear_tap(m, x, y, z0 + iz * h, rows, cols)
                if not inside:
                    continue
                g = (1 - b) * ((1 - a) * corr[r0, c0] + a * corr[r0, c0 + 1]) + b * (
                    (1 - a) * corr[r0 + 1, c0] + a * corr[r0 + 1, c0 + 1]
                )
                vol[ix, iy, iz] *= np.exp(g)


def naive_mart(cams, grid, images, volume):
    vol = volume.copy()
    x0, y0, z0 = (o + 0.5 * grid.spacing_mm for o in grid.origin_mm)
    rows, cols = cams[0].image_shape
    for _ in range(ITERATIONS):
        for v, cam in enumerate(cams):
            acc = np.zeros((numba.get_num_threads(), rows, cols))
            naive_forward(vol, cam.matrix, x0, y0, z0, grid.spacing_mm, acc)
            corr = log_ratio(
                images[v, :rows, :cols], acc.sum(axis=0).astype(np.float32), np.ones((rows, cols), bool)
            )
            naive_mart_update(vol, cam.matrix, x0, y0, z0, grid.spacing_mm, corr)
    return vol


# ------------------------------------------------------------------------------------------- parts
def project_mart(projector, images, volume):
    vol = volume.copy()
    valid = projector.valid & (images > 0)
    for _ in range(ITERATIONS):
        mart_sweep(projector, vol, images, valid, 1.0, range(N_VIEWS))
    return vol


def timed(fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - t, out


def warm_up() -> None:
    grid = Grid((-1, 1), (-1, 1), (-1, 1))
    cams = cameras((60, 60))[:2]
    p = Projector(cams, grid)
    images = p.forward_stack(np.ones(grid.shape, np.float32))
    vol = mfg(p, images)
    mart_sweep(p, vol, images, p.valid, 1.0, [0, 1])
    naive_mart(cams, grid, images, vol)


def against_baseline(grid: Grid, image_shape: tuple[int, int], baseline) -> dict:
    """Wall times of the project's 5 MART iterations and of ``baseline``'s, from the same MFG."""
    cams = cameras(image_shape)
    projector = Projector(cams, grid)
    images = dense_images(projector, grid)
    start = mfg(projector, images)
    t_ours, _ = timed(project_mart, projector, images, start)
    t_baseline, _ = timed(baseline, cams, grid, images, start)
    return {"voxels": grid.size, "ours_s": t_ours, "baseline_s": t_baseline}


def part_small() -> dict:
    return against_baseline(Grid((-8, 8), (-10, 10), (-8, 8), voxels_per_mm=8), (200, 200), numpy_mart)


def part_dense() -> dict:
    return against_baseline(
        Grid((-13.5, 13.5), (-13.5, 13.5), (-13.5, 13.5), voxels_per_mm=8), (400, 640), naive_mart
    )


def part_threads() -> list[dict]:
    """Forward projection (13 views of 640 x 400 px) of dense cubes on one thread and on all."""
    rows = []
    cams = cameras((400, 640))
    everyone = numba.config.NUMBA_NUM_THREADS
    for n in (8, 16, 24, 32, 48, 64):
        half = n / 16
        grid = Grid((-half, half), (-half, half), (-half, half))
        p = Projector(cams, grid)
        vol = np.ones(grid.shape, np.float32)
        times = {}
        for threads in (1, everyone):
            best = np.inf
            for _ in range(5):
                numba.set_num_threads(threads)
                acc = np.zeros((threads, N_VIEWS, 400, 640))
                t = time.perf_counter()
                K.forward(vol, p._coeffs, p._geom, p.shapes, acc)
                best = min(best, time.perf_counter() - t)
            times[threads] = best
        numba.set_num_threads(everyone)
        rows.append({"voxel_views": grid.size * N_VIEWS, "one_s": times[1], "all_s": times[everyone]})
    return rows


def part_skip_quality(skip_below: float) -> dict:
    """Q of MFG + 5 MART on the reference phantom (thesis set-up, images floored at 1e-3 of their peak)
    without and with the ``skip_below`` rule."""
    from reconstruction import quality, reconstruct, reference_phantom
    from sim.render import render

    grid = Grid(x_mm=(-6, 6), y_mm=(-7, 7), z_mm=(-6, 6), voxels_per_mm=8)
    cams = [
        PinholeCamera.look_at(
            (1000 * np.sin(t), 0, 1000 * np.cos(t)),
            (0, 0, 0),
            focal_length_mm=30,
            pixel_pitch_mm=0.0025,
            image_shape=(400, 400),
            principal_point_px=(200, 200),
        )
        for t in np.radians(np.linspace(-60, 60, N_VIEWS))
    ]
    truth = reference_phantom(grid)
    images = [np.maximum(im, 1e-3 * im.max()) for im in render(truth, grid, cams)]
    q = {
        s: quality(reconstruct(images, cams, grid, progress=False, skip_below=s), truth)
        for s in (0.0, skip_below)
    }
    return {"q_all": q[0.0], "q_skip": q[skip_below]}


FULL_GRID = dict(x_mm=(-20, 20), y_mm=(0, 50), z_mm=(-20, 20), voxels_per_mm=8)


def part_images(path: str) -> None:
    """The experiment-scale images of (d), saved to ``path`` (.npy)."""
    grid = Grid(**FULL_GRID)
    np.save(path, dense_images(Projector(cameras((400, 640)), grid), grid))


def part_full(images_path: str, skip_below: float = 0.0) -> dict:
    grid = Grid(**FULL_GRID)
    cams = cameras((400, 640))
    images = np.load(images_path)
    warm_up()
    t0 = time.perf_counter()
    projector = Projector(cams, grid)
    stack = projector.stack(list(images))
    valid = projector.valid & (stack > 0)
    volume = mfg(projector, stack)
    skip_faint(volume, skip_below)
    t_mfg = time.perf_counter() - t0
    its = []
    for _ in range(ITERATIONS):
        t = time.perf_counter()
        mart_sweep(projector, volume, stack, valid, 1.0, range(N_VIEWS))
        its.append(time.perf_counter() - t)
    return {
        "voxels": grid.size,
        "mfg_s": t_mfg,
        "iterations_s": its,
        "total_s": time.perf_counter() - t0,
        "nonzero_after_mfg": float((volume > 0).mean()),
        "peak_memory_mb": peak_memory_mb(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=["full", "images"])
    parser.add_argument("--images", help="(d)'s images file (.npy), for --part full and --part images")
    parser.add_argument("--skip-full", action="store_true")
    parser.add_argument(
        "--skip-below",
        type=float,
        default=0.0,
        help="also run (d) with reconstruct's skip_below rule at this value, and measure its Q effect",
    )
    args = parser.parse_args()
    if args.part == "full":
        print(json.dumps(part_full(args.images, args.skip_below)))
        return
    if args.part == "images":
        part_images(args.images)
        return
    print(
        f"bench_projector_kernels: numba {numba.__version__}, {numba.get_num_threads()} threads, "
        f"load average {os.getloadavg()[0]:.1f} (ratios are same-run; absolute times depend on the load)"
    )
    warm_up()
    s = part_small()
    print(
        f"(a) {s['voxels'] / 1e6:.2f} M voxels, 13 views of 200x200 px, {ITERATIONS} MART: project "
        f"{s['ours_s']:.2f} s, numpy bincount MART {s['baseline_s']:.2f} s: {s['baseline_s'] / s['ours_s']:.1f}x   "
        f"[target >= 8x]  (load {os.getloadavg()[0]:.1f})"
    )
    d = part_dense()
    print(
        f"(b) {d['voxels'] / 1e6:.1f} M voxels dense, 13 views of 640x400 px, {ITERATIONS} MART: project "
        f"{d['ours_s']:.2f} s, naive numba kernel {d['baseline_s']:.2f} s: {d['baseline_s'] / d['ours_s']:.2f}x   "
        f"[target >= 1.5x]  (load {os.getloadavg()[0]:.1f})"
    )
    print("(c) forward, 13 views, one thread vs all: voxel-views, one (ms), all (ms), speed-up")
    for r in part_threads():
        print(
            f"    {r['voxel_views']:>10d}  {1e3 * r['one_s']:8.2f}  {1e3 * r['all_s']:8.2f}  "
            f"{r['one_s'] / r['all_s']:.2f}x"
        )
    print(f"    (load {os.getloadavg()[0]:.1f})")
    if args.skip_full:
        return
    with tempfile.TemporaryDirectory() as tmp:
        images = Path(tmp) / "images.npy"
        subprocess.run([sys.executable, __file__, "--part", "images", "--images", str(images)], check=True)
        for skip in (0.0, args.skip_below) if args.skip_below > 0 else (0.0,):
            out = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--part",
                    "full",
                    "--images",
                    str(images),
                    "--skip-below",
                    str(skip),
                ],
                check=True,
                capture_output=True,
                text=True,
            )
            f = json.loads(out.stdout.strip().splitlines()[-1])
            print(
                f"(d) {f['voxels'] / 1e6:.1f} M voxels, 13 views of 640x400 px, all pixels positive, skip_below "
                f"{skip:g}: MFG {f['mfg_s']:.1f} s, MART "
                + ", ".join(f"{t:.1f}" for t in f["iterations_s"])
                + f" s; total {f['total_s']:.1f} s   [target < 20 s]; peak memory {f['peak_memory_mb'] / 1024:.2f} GB"
                f"   [target < 2 GB]; {100 * f['nonzero_after_mfg']:.0f} % of voxels non-zero after MFG  "
                f"(load {os.getloadavg()[0]:.1f})"
            )
    if args.skip_below > 0:
        q = part_skip_quality(args.skip_below)
        print(
            f"(e) reference phantom, images floored at 1e-3 of their peak, MFG + 5 MART: Q {q['q_all']:.4f}, "
            f"with skip_below {args.skip_below:g} {q['q_skip']:.4f}: difference {q['q_all'] - q['q_skip']:+.4f}"
            "   [target <= 0.001]"
        )


if __name__ == "__main__":
    main()
