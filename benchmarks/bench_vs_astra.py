"""This project's projector and SART/SIRT side by side with ASTRA's CPU projectors, on one 2D fan-beam slice.

The problem: a 96 x 96 slice (0.125 mm voxels, 12 x 12 mm) through the middle of the reference phantom
(:func:`reconstruction.phantoms.reference_phantom`: a ring 1 mm thick of radius 3.3 mm), seen by 13
pinhole cameras over 120 degrees at 1000 mm (f = 30 mm, 2.5 um pixels: 12 px/mm at the axis), one row
of 200 pixels each, so each camera is a fan beam in the slice's plane. Here the slice is a grid one
voxel thick and the images are 1 x 200 px; in ASTRA (astra-toolbox, Palenstijn et al. 2011; van Aarle
et al. 2016) it is a ``fanflat`` geometry with the same source distance and the detector's pixels
(in object space at the axis, 2.5 um x 1000 / 30), for its CPU projectors ``strip_fanflat`` (the area
of each voxel-strip overlap) and ``line_fanflat`` (the length of each ray in each voxel).

The data are neither model's: the slice's line integrals by :mod:`sim.line_integral` (rays marched
through its bilinear interpolant, four rays per pixel). Both sides start from a uniform volume whose
projections carry the data's light, clamp at zero, relaxation 1 and, for SART, the views in order
(ASTRA counts one view as one SART iteration: 13 per sweep). Reported, in one run:

- Q (:func:`reconstruction.quality.quality`) after 5, 10 and 20 iterations of SART and SIRT;
- time per iteration (wall, median of 3 runs of 20 iterations) and the ratio ours / ASTRA's;
- the forward projections of the phantom: relative L2 difference between ours and ASTRA's after the
  least-squares scale between them (the two normalise differently: ours puts each voxel's total, a
  fraction of which falls outside the single image row, in the image; ASTRA the overlap area over the
  pixel width, mm) and that scale;
- the correlation of the volumes reconstructed by the two (20 iterations).

Run: ``python benchmarks/bench_vs_astra.py`` (needs the optional extra: ``pip install -e '.[peer]'``;
about a minute on the 2-core machine). ``--markdown`` prints the README's table.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reconstruction import Grid, PinholeCamera, Projector, quality, reconstruct  # noqa: E402
from reconstruction.phantoms import reference_phantom  # noqa: E402
from sim.line_integral import line_integrals  # noqa: E402

N_VOXELS = 96
HALF_WIDTH_MM = 6.0
N_VIEWS = 13
ARC_DEG = 120.0
DISTANCE_MM = 1000.0
FOCAL_MM = 30.0
PITCH_MM = 0.0025
N_DET = 200
CHECKPOINTS = (5, 10, 20)
REPEATS = 3


def slice_grid() -> Grid:
    h = 2 * HALF_WIDTH_MM / N_VOXELS
    return Grid(
        (-HALF_WIDTH_MM, HALF_WIDTH_MM), (-h / 2, h / 2), (-HALF_WIDTH_MM, HALF_WIDTH_MM), voxels_per_mm=1 / h
    )


def cameras() -> list[PinholeCamera]:
    """The fan beams: one row of ``N_DET`` pixels in the slice's plane (y = 0)."""
    out = []
    for theta in np.radians(np.linspace(-ARC_DEG / 2, ARC_DEG / 2, N_VIEWS)):
        position = (DISTANCE_MM * np.sin(theta), 0.0, DISTANCE_MM * np.cos(theta))
        out.append(PinholeCamera.look_at(position, (0.0, 0.0, 0.0), focal_length_mm=FOCAL_MM,
                                         pixel_pitch_mm=PITCH_MM, image_shape=(1, N_DET)))  # fmt: skip
    return out


def to_astra(volume: np.ndarray) -> np.ndarray:
    """Our ``[ix, 0, iz]`` slice as ASTRA's ``[row, col]`` image (rows along Z, columns along X; the
    camera angles then map one to one: checked by the forward projections' agreement)."""
    return np.ascontiguousarray(volume[:, 0, :].T, dtype=np.float32)


def from_astra(image: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(image.T[:, None, :], dtype=np.float32)


class Astra:
    """ASTRA's 2D CPU projectors and algorithms on the same geometry."""

    def __init__(self, projector_type: str) -> None:
        import astra

        self.astra = astra
        self.vol_geom = astra.create_vol_geom(N_VOXELS, N_VOXELS, -HALF_WIDTH_MM, HALF_WIDTH_MM,
                                              -HALF_WIDTH_MM, HALF_WIDTH_MM)  # fmt: skip
        angles = np.radians(np.linspace(-ARC_DEG / 2, ARC_DEG / 2, N_VIEWS))
        det_width_mm = PITCH_MM * DISTANCE_MM / FOCAL_MM
        self.proj_geom = astra.create_proj_geom("fanflat", det_width_mm, N_DET, angles, DISTANCE_MM, 0.0)
        self.projector = astra.create_projector(projector_type, self.proj_geom, self.vol_geom)

    def forward(self, image: np.ndarray) -> np.ndarray:
        sino_id, sino = self.astra.create_sino(image, self.projector)
        self.astra.data2d.delete(sino_id)
        return sino

    def reconstruct(self, method: str, sinogram: np.ndarray, start: np.ndarray, checkpoints, on_checkpoint):
        """Run ``method`` (SART / SIRT) from ``start``, calling ``on_checkpoint(n, image)`` at each count
        of full iterations; returns the seconds spent iterating."""
        a = self.astra
        sino_id = a.data2d.create("-sino", self.proj_geom, sinogram)
        rec_id = a.data2d.create("-vol", self.vol_geom, start)
        cfg = a.astra_dict(method)
        option = {"MinConstraint": 0.0, **({"ProjectionOrder": "sequential"} if method == "SART" else {})}
        cfg.update(
            ProjectorId=self.projector, ProjectionDataId=sino_id, ReconstructionDataId=rec_id, option=option
        )
        alg = a.algorithm.create(cfg)
        per_iteration = N_VIEWS if method == "SART" else 1
        spent, done = 0.0, 0
        try:
            for n in checkpoints:
                t0 = time.perf_counter()
                a.algorithm.run(alg, (n - done) * per_iteration)
                spent += time.perf_counter() - t0
                done = n
                on_checkpoint(n, a.data2d.get(rec_id))
        finally:
            a.algorithm.delete(alg)
            a.data2d.delete([sino_id, rec_id])
        return spent


def uniform_start(forward, shape, data_sum: float) -> np.ndarray:
    """A uniform volume whose projections carry the data's light under ``forward``."""
    ones = np.ones(shape, np.float32)
    return ones * np.float32(data_sum / float(np.sum(forward(ones))))


def scaled_l2(ours: np.ndarray, theirs: np.ndarray) -> tuple[float, float]:
    """(relative L2 difference after the least-squares scale, the scale) of ``ours`` against ``theirs``."""
    a, b = ours.ravel().astype(np.float64), theirs.ravel().astype(np.float64)
    scale = float(a @ b / (a @ a))
    return float(np.linalg.norm(scale * a - b) / np.linalg.norm(b)), scale


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(np.ravel(a), np.ravel(b))[0, 1])


def ours_run(method: str, data: np.ndarray, cams, grid: Grid, truth: np.ndarray):
    """Q at the checkpoints, seconds per iteration (after the set-up and first guess), last volume."""
    qs: dict[int, float] = {}
    last: list[np.ndarray] = []
    stamps: list[float] = []

    def timed(done: int, volume: np.ndarray) -> None:
        now = time.perf_counter()
        if done in CHECKPOINTS:
            qs[done] = quality(volume, truth)
        if done == CHECKPOINTS[-1]:
            last.append(volume.copy())
        if done in (1, CHECKPOINTS[-1]):
            stamps.append(now)

    images = [row[None, :] for row in data]
    reconstruct(images, cams, grid, method=method, iterations=CHECKPOINTS[-1], first_guess="uniform",
                progress=False, on_iteration=timed)  # fmt: skip
    per_iteration = (stamps[1] - stamps[0]) / (CHECKPOINTS[-1] - 1)
    return qs, per_iteration, last[0]


def astra_run(peer: Astra, method: str, data: np.ndarray, truth: np.ndarray):
    qs: dict[int, float] = {}
    last: list[np.ndarray] = []
    start = uniform_start(peer.forward, (N_VOXELS, N_VOXELS), float(np.clip(data, 0, None).sum()))

    def on_checkpoint(n: int, image: np.ndarray) -> None:
        qs[n] = quality(from_astra(image), truth)
        if n == CHECKPOINTS[-1]:
            last.append(from_astra(image))

    spent = peer.reconstruct(method.upper(), data.astype(np.float32), start, CHECKPOINTS, on_checkpoint)
    return qs, spent / CHECKPOINTS[-1], last[0]


def run() -> dict:
    grid, cams = slice_grid(), cameras()
    truth = reference_phantom(grid)
    data = np.stack([line_integrals(truth[None], grid, cam, supersample=2)[0, 0, 0] for cam in cams])
    projector = Projector(cams, grid)
    forward_ours = np.stack([image[0] for image in projector.forward(truth)])
    peers = {"strip": Astra("strip_fanflat"), "line": Astra("line_fanflat")}
    results: dict = {"load_before": _load(), "forward": {}, "methods": {}}
    for name, peer in peers.items():
        results["forward"][name] = scaled_l2(forward_ours, peer.forward(to_astra(truth)))
    results["forward"]["line integrals"] = scaled_l2(forward_ours, data)
    results["forward"]["strip vs line integrals"] = scaled_l2(peers["strip"].forward(to_astra(truth)), data)
    for method in ("sart", "sirt"):
        rows = {}
        runs = [ours_run(method, data, cams, grid, truth) for _ in range(REPEATS)]
        rows["ours"] = (runs[0][0], statistics.median(r[1] for r in runs), runs[0][2])
        for name, peer in peers.items():
            runs = [astra_run(peer, method, data, truth) for _ in range(REPEATS)]
            rows[f"ASTRA {name}"] = (runs[0][0], statistics.median(r[1] for r in runs), runs[0][2])
        results["methods"][method] = rows
    results["load_after"] = _load()
    return results


def _load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def print_results(results: dict, markdown: bool) -> None:
    print(f"load average before: {results['load_before']}, after: {results['load_after']}")
    print("forward projection of the phantom, ours against:")
    for name, (l2, scale) in results["forward"].items():
        print(f"  {name:>24}: relative L2 {100 * l2:.3f} % after scale {scale:.4f}")
    header = "| method | model | " + " | ".join(f"Q after {n}" for n in CHECKPOINTS)
    header += " | ms per iteration | time vs ASTRA strip | volume correlation with ours (20 it.) |"
    print(header)
    print("|" + " --- |" * (header.count("|") - 1))
    for method, rows in results["methods"].items():
        strip_time = rows["ASTRA strip"][1]
        for model, (qs, per_iteration, volume) in rows.items():
            corr = correlation(volume, rows["ours"][2])
            cells = [method.upper(), model, *(f"{qs[n]:.4f}" for n in CHECKPOINTS), f"{1e3 * per_iteration:.2f}",
                     f"{per_iteration / strip_time:.2f}x", f"{corr:.5f}"]  # fmt: skip
            print("| " + " | ".join(cells) + " |")
    if not markdown:
        for method, rows in results["methods"].items():
            for n in CHECKPOINTS:
                gap = max(abs(rows["ours"][0][n] - rows[k][0][n]) for k in rows if k != "ours")
                print(f"{method.upper()} after {n}: largest |Q ours - Q ASTRA| = {gap:.5f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--markdown", action="store_true", help="print the README's table")
    args = parser.parse_args()
    results = run()
    print_results(results, args.markdown)


if __name__ == "__main__":
    main()
