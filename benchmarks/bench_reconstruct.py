"""Reconstruction benchmark: the experiment's full scale, and matrix-free vs an explicit CSR matrix.

(a) Full scale: 40 x 50 x 40 mm at 8 voxels/mm (320 x 400 x 320 = 41 M voxels), 13 views of 640 x 400 px
    on a 120 degree arc at 600 mm (about 7 px/mm), MFG + 5 MART iterations: wall time, voxel-view
    updates per second, peak memory (ru_maxrss). Targets: < 60 s, < 3 GB.
(b) Reduced scale: 20 x 25 x 20 mm (160 x 200 x 160 = 5.1 M voxels), same cameras; the same block-MART
    update with a precomputed scipy.sparse CSR matrix per view, against the matrix-free projector:
    matrix build time, per-iteration times, end-to-end times (set-up + MFG + 5 iterations), peak
    memory, ratios and both Q. Targets: >= 4x end to end, >= 1.5x per iteration, >= 5x less memory,
    Q equal within 0.01.

The cameras are ``PolynomialCamera`` models (cubic, as calibrated on the rig) fitted to points that
the true pinhole cameras project from a 3D lattice filling the volume, when ``reconstruction.polynomial``
is importable; otherwise the pinhole cameras themselves. The images are rendered through the true
pinhole cameras by ``sim.render`` (a different model from the projector). Every part runs in its own
subprocess so that each peak memory is its own.

Run: ``python benchmarks/bench_reconstruct.py`` (about 3-5 minutes on the 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reconstruction import ConicalSheetPhantom, Grid, PinholeCamera, Projector, quality  # noqa: E402
from reconstruction.first_guess import mfg  # noqa: E402
from reconstruction.mart import log_ratio, mart_sweep  # noqa: E402

ITERATIONS = 5
N_VIEWS = 13
SCALES = {
    "full": dict(
        grid=Grid(x_mm=(-20, 20), y_mm=(0, 50), z_mm=(-20, 20), voxels_per_mm=8),
        phantom=ConicalSheetPhantom(base_radius_mm=5.0, half_angle_deg=17.0, thickness_mm=2.0,
                                    length_mm=40.0, base_mm=(0.0, 5.0, 0.0), axis_clear_mm=1.5),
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
        cams.append(PinholeCamera.look_at(position, centre, focal_length_mm=84.0, pixel_pitch_mm=0.02,
                                          image_shape=(400, 640)))
    return cams


def reconstruction_cameras(grid: Grid) -> tuple[list, str]:
    """Polynomial cameras fitted to the pinhole cameras if the model exists, else the pinholes."""
    pinholes = pinhole_cameras(grid)
    try:
        from reconstruction.polynomial import PolynomialCamera
    except ImportError:
        return pinholes, "pinhole (reconstruction.polynomial not available)"
    lo = np.asarray(grid.origin_mm)
    hi = lo + np.asarray(grid.shape) * grid.spacing_mm
    axes = [np.linspace(lo[k], hi[k], n) for k, n in enumerate((9, 11, 5))]
    world = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    cams = [PolynomialCamera.fit(world, cam.project(world), cam.image_shape, order=3) for cam in pinholes]
    fitted = [c[0] if isinstance(c, tuple) else c for c in cams]
    rms = max(float(np.sqrt(np.mean(np.sum((c.project(world) - p.project(world)) ** 2, axis=1))))
              for c, p in zip(fitted, pinholes, strict=True))
    return fitted, f"polynomial (order 3, fitted to pinhole-projected points; worst RMS {rms:.3f} px)"


def peak_memory_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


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
    cams, camera_model = reconstruction_cameras(grid)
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
    per_iteration = []
    for _ in range(ITERATIONS):
        t = time.perf_counter()
        mart_sweep(projector, volume, stack, valid, 1.0, range(N_VIEWS))
        per_iteration.append(time.perf_counter() - t)
    wall = time.perf_counter() - t0
    memory = peak_memory_mb()
    q = quality(volume, np.load(workdir / f"{scale}_truth.npy"))
    return {"camera_model": camera_model, "setup_s": t_setup, "mfg_s": t_mfg, "iterations_s": per_iteration,
            "end_to_end_s": wall, "peak_memory_mb": memory, "q": q, "nonzero_after_mfg": nonzero_mfg,
            "voxels": grid.size}


def part_csr(scale: str, workdir: Path) -> dict:
    """The same MFG + block MART with an explicit CSR matrix per view (scipy.sparse matvecs)."""
    grid = SCALES[scale]["grid"]
    cams, camera_model = reconstruction_cameras(grid)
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
    per_iteration = []
    for _ in range(ITERATIONS):
        t = time.perf_counter()
        for a, m, ok in zip(matrices, measured, valid, strict=True):
            correction = log_ratio(m, (a @ volume).astype(np.float32), ok)
            volume *= np.exp(a.T @ correction).astype(np.float32)
        per_iteration.append(time.perf_counter() - t)
    wall = time.perf_counter() - t0
    memory = peak_memory_mb()
    nnz = sum(a.nnz for a in matrices)
    matrix_mb = sum(a.data.nbytes + a.indices.nbytes + a.indptr.nbytes for a in matrices) / 2**20
    del matrices
    q = quality(volume.reshape(grid.shape), np.load(workdir / f"{scale}_truth.npy"))
    return {"camera_model": camera_model, "build_s": t_build, "mfg_s": t_mfg, "iterations_s": per_iteration,
            "end_to_end_s": wall, "peak_memory_mb": memory, "q": q, "nnz": nnz, "matrix_mb": matrix_mb}


PARTS = {"render": part_render, "matrix-free": part_matrix_free, "csr": part_csr}


# ----------------------------------------------------------------------------------------- driver
def run_part(part: str, scale: str, workdir: Path) -> dict:
    command = [sys.executable, __file__, "--part", part, "--scale", scale, "--workdir", str(workdir)]
    out = subprocess.run(command, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def report() -> None:
    import numba

    print(f"bench_reconstruct: numba {numba.__version__}, {numba.get_num_threads()} threads, "
          f"load average {os.getloadavg()[0]:.1f} (machine shared with other work)")
    with tempfile.TemporaryDirectory(prefix="bench_reconstruct_") as tmp:
        workdir = Path(tmp)
        r = run_part("render", "full", workdir)
        print(f"(a) full scale: rendered phantom in {r['render_s']:.1f} s "
              f"({100 * r['nonzero_fraction']:.1f} % non-zero voxels)")
        a = run_part("matrix-free", "full", workdir)
        updates = ITERATIONS * N_VIEWS * a["voxels"]
        its = sum(a["iterations_s"])
        print(f"    cameras: {a['camera_model']}")
        print(f"    grid 320x400x320 = {a['voxels'] / 1e6:.1f} M voxels, {N_VIEWS} views of 640x400 px")
        print(f"    set-up {a['setup_s']:.2f} s, MFG {a['mfg_s']:.2f} s, MART iterations "
              + ", ".join(f"{t:.2f}" for t in a["iterations_s"]) + " s")
        print(f"    wall time (set-up + MFG + {ITERATIONS} MART) {a['end_to_end_s']:.1f} s   [target < 60 s]")
        print(f"    voxel-view updates: {updates / 1e9:.2f} G in {its:.1f} s = {updates / its / 1e6:.0f} M/s "
              f"(nominal; {100 * a['nonzero_after_mfg']:.1f} % of voxels non-zero after MFG, zeros skipped)")
        print(f"    peak memory {a['peak_memory_mb'] / 1024:.2f} GB   [target < 3 GB];  Q = {a['q']:.4f}")

        r = run_part("render", "reduced", workdir)
        mf = run_part("matrix-free", "reduced", workdir)
        csr = run_part("csr", "reduced", workdir)
        print(f"(b) reduced scale 160x200x160 = {mf['voxels'] / 1e6:.2f} M voxels, {N_VIEWS} views "
              f"(cameras: {mf['camera_model']})")
        print(f"    CSR: build {csr['build_s']:.1f} s ({csr['nnz'] / 1e6:.0f} M non-zeros, "
              f"{csr['matrix_mb']:.0f} MB), MFG {csr['mfg_s']:.2f} s, iterations "
              + ", ".join(f"{t:.2f}" for t in csr["iterations_s"]) + " s")
        print(f"    matrix-free: set-up {mf['setup_s']:.2f} s, MFG {mf['mfg_s']:.2f} s, iterations "
              + ", ".join(f"{t:.2f}" for t in mf["iterations_s"]) + " s")
        e2e = csr["end_to_end_s"] / mf["end_to_end_s"]
        per_it = np.mean(csr["iterations_s"]) / np.mean(mf["iterations_s"])
        mem = csr["peak_memory_mb"] / mf["peak_memory_mb"]
        print(f"    end to end: CSR {csr['end_to_end_s']:.1f} s, matrix-free {mf['end_to_end_s']:.1f} s: "
              f"{e2e:.1f}x   [target >= 4x]")
        print(f"    per iteration: CSR {np.mean(csr['iterations_s']):.2f} s, matrix-free "
              f"{np.mean(mf['iterations_s']):.2f} s: {per_it:.1f}x   [target >= 1.5x]")
        print(f"    peak memory: CSR {csr['peak_memory_mb']:.0f} MB, matrix-free "
              f"{mf['peak_memory_mb']:.0f} MB: {mem:.1f}x less   [target >= 5x]")
        print(f"    Q: CSR {csr['q']:.4f}, matrix-free {mf['q']:.4f}, "
              f"difference {abs(csr['q'] - mf['q']):.5f}   [target <= 0.01]")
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
