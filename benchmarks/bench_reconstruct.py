"""Reconstruction benchmark: the experiment's full scale, and matrix-free vs an explicit CSR matrix.

(a) Full scale: 40 x 50 x 40 mm at 8 voxels/mm (320 x 400 x 320 = 41 M voxels), 13 views of 640 x 400 px
    on a 120 degree arc at 600 mm (about 7 px/mm), MFG + 5 MART iterations: wall time, voxel-view
    updates per second, peak memory (VmHWM). Targets: < 60 s, < 3 GB.
(b) Reduced scale: 20 x 25 x 20 mm (160 x 200 x 160 = 5.1 M voxels), same cameras; the same block-MART
    update with a precomputed scipy.sparse CSR matrix per view, against the matrix-free projector:
    matrix build time, per-iteration times, end-to-end times (set-up + MFG + 5 iterations), peak
    memory, ratios and both Q. Targets: >= 4x end to end, >= 1.5x per iteration, >= 5x less memory,
    Q equal within 0.01.

The cameras are ``PolynomialCamera`` models (cubic, as calibrated on the rig) fitted by
``reconstruction.calibration.calibrate_view`` from plate images rendered through the true pinhole
cameras (the design's dual-plane plate at three depths). The images are rendered through the true
pinhole cameras by ``sim.render`` (a different model from the projector). Every part runs in its own
subprocess so that each peak memory is its own.

Run: ``python benchmarks/bench_reconstruct.py`` (about 3-5 minutes on the 2-core machine).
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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.memory import peak_memory_mb  # noqa: E402
from reconstruction import ConicalSheetPhantom, Grid, PinholeCamera, Projector, quality  # noqa: E402
from reconstruction.algorithms.first_guess import mfg  # noqa: E402
from reconstruction.algorithms.mart import log_ratio, mart_sweep  # noqa: E402

ITERATIONS = 5
N_VIEWS = 13
SCALES = {
    "full": dict(
        grid=Grid(x_mm=(-20, 20), y_mm=(0, 50), z_mm=(-20, 20), voxels_per_mm=8),
        phantom=ConicalSheetPhantom(
            base_radius_mm=5.0,
            half_angle_deg=17.0,
            thickness_mm=2.0,
            length_mm=40.0,
            base_mm=(0.0, 5.0, 0.0),
            axis_clear_mm=1.5,
        ),
    ),
    "reduced": dict(
        grid=Grid(x_mm=(-10, 10), y_mm=(0, 25), z_mm=(-10, 10), voxels_per_mm=8),
        phantom=ConicalSheetPhantom().scaled(20 / 12, base_mm=(0.0, 2.5, 0.0)),
    ),
}


def pinhole_cameras(grid: Grid) -> list[PinholeCamera]:
    """13 views on a 120 degree arc, 600 mm from the axis, 7 px/mm at the axis, 640 x 400 px."""
    centre = np.asarray(grid.origin_mm) + 0.5 * np.asarray(grid.shape) * grid.spacing_mm
    cams = []
    for theta in np.radians(np.linspace(-60, 60, N_VIEWS)):
        position = centre + 600.0 * np.array([np.sin(theta), 0.0, np.cos(theta)])
        cams.append(
            PinholeCamera.look_at(
                position, centre, focal_length_mm=84.0, pixel_pitch_mm=0.02, image_shape=(400, 640)
            )
        )
    return cams


PLATE_Z_MM = (-15.0, 0.0, 15.0)
"""Plate positions of the calibration traverse (a single dual-plane position cannot fix the cubic model
over a 40 mm deep volume: docs/calibration.md)."""


def part_calibrate(scale: str, workdir: Path) -> dict:
    """Fit a polynomial camera per view from rendered dual-plane plate images (a three-position traverse)."""
    from reconstruction.calibration import (
        PLATES,
        PlatePlacement,
        calibrate_view,
        reprojection_error,
        volume_points,
    )
    from reconstruction.cameras.io import save_camera_json
    from sim.plate import render_plate, uneven_illumination

    grid = SCALES[scale]["grid"]
    lo = np.asarray(grid.origin_mm)
    hi = lo + np.asarray(grid.shape) * grid.spacing_mm
    centre = 0.5 * (lo + hi)
    plate = PLATES["design-dual-plane"]
    placements = [PlatePlacement((centre[0], centre[1], z)) for z in PLATE_Z_MM]
    points = volume_points(*((lo[k], hi[k]) for k in range(3)))
    t0 = time.perf_counter()
    accuracy = []
    for k, truth in enumerate(pinhole_cameras(grid)):
        rng = np.random.default_rng(k)
        images = [
            render_plate(
                truth,
                plate,
                placement,
                blur_sigma_px=1.0,
                noise_std=2.0,
                rng=rng,
                illumination=uneven_illumination(truth.image_shape),
            )
            for placement in placements
        ]
        calibration = calibrate_view(images, plate, placements=placements, view=f"view {k}")
        save_camera_json(calibration.camera, workdir / f"{scale}_camera_{k:02d}.json")
        accuracy.append(reprojection_error(calibration.camera, truth, points).rms_px)
    return {"calibrate_s": time.perf_counter() - t0, "worst_rms_px": max(accuracy)}


def reconstruction_cameras(scale: str, workdir: Path) -> tuple[list, str]:
    """The polynomial cameras of :func:`part_calibrate` (fitted from rendered plate images)."""
    from reconstruction.cameras.io import load_camera_json

    cams = [load_camera_json(workdir / f"{scale}_camera_{k:02d}.json") for k in range(N_VIEWS)]
    return cams, f"{type(cams[0]).__name__} fitted from rendered plates ({len(PLATE_Z_MM)}-position traverse)"


# ------------------------------------------------------------------------------------------ parts
def part_render(scale: str, workdir: Path) -> dict:
    from sim.render import render

    grid, phantom = SCALES[scale]["grid"], SCALES[scale]["phantom"]
    t0 = time.perf_counter()
    truth = phantom.sample(grid)
    images = render(truth, grid, pinhole_cameras(grid))
    np.save(workdir / f"{scale}_truth.npy", truth)
    np.save(workdir / f"{scale}_images.npy", np.stack(images))
    return {"render_s": time.perf_counter() - t0, "nonzero_fraction": float((truth > 0).mean())}


def _warm_up() -> None:
    """Load the cached numba kernels on a tiny problem so that timings exclude the JIT load."""
    grid = Grid((-1, 1), (-1, 1), (-1, 1))
    cams = pinhole_cameras(grid)[:2]
    p = Projector(cams, grid)
    images = p.forward_stack(np.ones(grid.shape, np.float32))
    vol = mfg(p, images)
    mart_sweep(p, vol, images, p.valid, 1.0, [0, 1])
    p.matrix(0)


def part_matrix_free(scale: str, workdir: Path) -> dict:
    grid = SCALES[scale]["grid"]
    cams, camera_model = reconstruction_cameras(scale, workdir)
    images = list(np.load(workdir / f"{scale}_images.npy"))
    _warm_up()
    t0 = time.perf_counter()
    projector = Projector(cams, grid)
    stack = projector.stack(images)
    valid = projector.valid & (stack > 0)
    t_setup = time.perf_counter() - t0
    volume = mfg(projector, stack)
    t_mfg = time.perf_counter() - t0 - t_setup
    nonzero_mfg = float((volume > 0).mean())
    per_iteration, cpu_per_iteration = [], []
    for _ in range(ITERATIONS):
        t, c = time.perf_counter(), time.process_time()
        mart_sweep(projector, volume, stack, valid, 1.0, range(N_VIEWS))
        per_iteration.append(time.perf_counter() - t)
        cpu_per_iteration.append(time.process_time() - c)
    wall = time.perf_counter() - t0
    memory = peak_memory_mb()
    q = quality(volume, np.load(workdir / f"{scale}_truth.npy"))
    return {
        "camera_model": camera_model,
        "setup_s": t_setup,
        "mfg_s": t_mfg,
        "iterations_s": per_iteration,
        "iterations_cpu_s": cpu_per_iteration,
        "end_to_end_s": wall,
        "peak_memory_mb": memory,
        "q": q,
        "nonzero_after_mfg": nonzero_mfg,
        "voxels": grid.size,
    }


def part_csr(scale: str, workdir: Path) -> dict:
    """The same MFG + block MART with an explicit CSR matrix per view (scipy.sparse matvecs)."""
    grid = SCALES[scale]["grid"]
    cams, camera_model = reconstruction_cameras(scale, workdir)
    images = list(np.load(workdir / f"{scale}_images.npy"))
    _warm_up()
    t0 = time.perf_counter()
    projector = Projector(cams, grid)  # used only to build the matrices and check the images
    stack = projector.stack(images)
    matrices = [projector.matrix(v) for v in range(N_VIEWS)]
    t_build = time.perf_counter() - t0
    measured = [stack[v].ravel() for v in range(N_VIEWS)]
    valid = [(projector.valid[v].ravel() > 0) & (m > 0) for v, m in enumerate(measured)]
    # MFG: geometric mean over the views that see a voxel of its back projections
    log_sum = np.zeros(grid.size)
    seen = np.zeros(grid.size, dtype=np.int64)
    blank = np.zeros(grid.size, dtype=bool)
    for a, m in zip(matrices, measured, strict=True):
        back = a.T @ np.clip(m, 0, None)
        sees = (a.T @ np.ones(a.shape[0], np.float32)) > 0
        seen += sees
        blank |= sees & (back <= 0)
        log_sum[sees & (back > 0)] += np.log(back[sees & (back > 0)])
    volume = np.where(blank | (seen == 0), 0.0, np.exp(log_sum / np.maximum(seen, 1))).astype(np.float32)
    t_mfg = time.perf_counter() - t0 - t_build
    per_iteration, cpu_per_iteration = [], []
    for _ in range(ITERATIONS):
        t, c = time.perf_counter(), time.process_time()
        for a, m, ok in zip(matrices, measured, valid, strict=True):
            correction = log_ratio(m, (a @ volume).astype(np.float32), ok)
            volume *= np.exp(a.T @ correction).astype(np.float32)
        per_iteration.append(time.perf_counter() - t)
        cpu_per_iteration.append(time.process_time() - c)
    wall = time.perf_counter() - t0
    memory = peak_memory_mb()
    nnz = sum(a.nnz for a in matrices)
    matrix_mb = sum(a.data.nbytes + a.indices.nbytes + a.indptr.nbytes for a in matrices) / 2**20
    del matrices
    q = quality(volume.reshape(grid.shape), np.load(workdir / f"{scale}_truth.npy"))
    return {
        "camera_model": camera_model,
        "build_s": t_build,
        "mfg_s": t_mfg,
        "iterations_s": per_iteration,
        "iterations_cpu_s": cpu_per_iteration,
        "end_to_end_s": wall,
        "peak_memory_mb": memory,
        "q": q,
        "nnz": nnz,
        "matrix_mb": matrix_mb,
    }


PARTS = {"render": part_render, "calibrate": part_calibrate, "matrix-free": part_matrix_free, "csr": part_csr}


# ----------------------------------------------------------------------------------------- driver
def run_part(part: str, scale: str, workdir: Path) -> dict:
    command = [sys.executable, __file__, "--part", part, "--scale", scale, "--workdir", str(workdir)]
    out = subprocess.run(command, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def report() -> None:
    import numba

    print(
        f"bench_reconstruct: numba {numba.__version__}, {numba.get_num_threads()} threads, "
        f"load average {os.getloadavg()[0]:.1f} (machine shared with other work)"
    )
    with tempfile.TemporaryDirectory(prefix="bench_reconstruct_") as tmp:
        workdir = Path(tmp)
        r = run_part("render", "full", workdir)
        print(
            f"(a) full scale: rendered phantom in {r['render_s']:.1f} s "
            f"({100 * r['nonzero_fraction']:.1f} % non-zero voxels)"
        )
        c = run_part("calibrate", "full", workdir)
        print(
            f"    calibrated {N_VIEWS} polynomial cameras from rendered plates in {c['calibrate_s']:.1f} s; "
            f"worst accuracy over the volume {c['worst_rms_px']:.3f} px RMS"
        )
        a = run_part("matrix-free", "full", workdir)
        updates = ITERATIONS * N_VIEWS * a["voxels"]
        its = sum(a["iterations_s"])
        print(f"    cameras: {a['camera_model']}")
        print(f"    grid 320x400x320 = {a['voxels'] / 1e6:.1f} M voxels, {N_VIEWS} views of 640x400 px")
        print(
            f"    set-up {a['setup_s']:.2f} s, MFG {a['mfg_s']:.2f} s, MART iterations "
            + ", ".join(f"{t:.2f}" for t in a["iterations_s"])
            + " s"
        )
        print(f"    wall time (set-up + MFG + {ITERATIONS} MART) {a['end_to_end_s']:.1f} s   [target < 60 s]")
        print(
            f"    voxel-view updates: {updates / 1e9:.2f} G in {its:.1f} s = {updates / its / 1e6:.0f} M/s "
            f"(nominal; {100 * a['nonzero_after_mfg']:.1f} % of voxels non-zero after MFG, zeros skipped)"
        )
        print(f"    peak memory {a['peak_memory_mb'] / 1024:.2f} GB   [target < 3 GB];  Q = {a['q']:.4f}")

        r = run_part("render", "reduced", workdir)
        run_part("calibrate", "reduced", workdir)
        mf = run_part("matrix-free", "reduced", workdir)
        csr = run_part("csr", "reduced", workdir)
        print(
            f"(b) reduced scale 160x200x160 = {mf['voxels'] / 1e6:.2f} M voxels, {N_VIEWS} views "
            f"(cameras: {mf['camera_model']})"
        )
        print(
            f"    CSR: build {csr['build_s']:.1f} s ({csr['nnz'] / 1e6:.0f} M non-zeros, "
            f"{csr['matrix_mb']:.0f} MB), MFG {csr['mfg_s']:.2f} s, iterations "
            + ", ".join(f"{t:.2f}" for t in csr["iterations_s"])
            + " s"
        )
        print(
            f"    matrix-free: set-up {mf['setup_s']:.2f} s, MFG {mf['mfg_s']:.2f} s, iterations "
            + ", ".join(f"{t:.2f}" for t in mf["iterations_s"])
            + " s"
        )
        e2e = csr["end_to_end_s"] / mf["end_to_end_s"]
        per_it = np.mean(csr["iterations_s"]) / np.mean(mf["iterations_s"])
        per_it_cpu = np.mean(csr["iterations_cpu_s"]) / np.mean(mf["iterations_cpu_s"])
        mem = csr["peak_memory_mb"] / mf["peak_memory_mb"]
        print(
            f"    end to end: CSR {csr['end_to_end_s']:.1f} s, matrix-free {mf['end_to_end_s']:.1f} s: "
            f"{e2e:.1f}x   [target >= 4x]"
        )
        print(
            f"    per iteration: CSR {np.mean(csr['iterations_s']):.2f} s, matrix-free "
            f"{np.mean(mf['iterations_s']):.2f} s: {per_it:.2f}x   [target >= 1.5x]"
        )
        print(
            f"    per iteration, CPU time (all threads): CSR {np.mean(csr['iterations_cpu_s']):.2f} s, "
            f"matrix-free {np.mean(mf['iterations_cpu_s']):.2f} s: {per_it_cpu:.2f}x"
        )
        print(
            f"    peak memory: CSR {csr['peak_memory_mb']:.0f} MB, matrix-free "
            f"{mf['peak_memory_mb']:.0f} MB: {mem:.1f}x less   [target >= 5x]"
        )
        print(
            f"    Q: CSR {csr['q']:.4f}, matrix-free {mf['q']:.4f}, "
            f"difference {abs(csr['q'] - mf['q']):.5f}   [target <= 0.01]"
        )
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=sorted(PARTS))
    parser.add_argument("--scale", choices=sorted(SCALES), default="full")
    parser.add_argument("--workdir", type=Path)
    args = parser.parse_args()
    if args.part is None:
        report()
    else:
        print(json.dumps(PARTS[args.part](args.scale, args.workdir)))


if __name__ == "__main__":
    main()
