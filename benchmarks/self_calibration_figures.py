"""Figures and numbers of docs/self-calibration.md: Q against injected error with and without
self-calibration (the thesis's figure 3.7 with the fix), and a disparity map before/after.

Set-up (the tests'): half-scale reference phantom, 48 x 56 x 48 voxels, 9 pinhole views over 120 deg,
200 x 200 px, images by sim.render; Q of MART (5 iterations) against the phantom. Two kinds of error:
a uniform u shift of view 9 (the last one MART processes) of 0..3 px, and a smooth (affine) distortion of
views 2, 5 and 8 scaled to at most 0..2 px over the flame. Self-calibration with the default settings.

    python benchmarks/self_calibration_figures.py      # 208 s with a cold numba cache (idle 2-core machine)
    python benchmarks/self_calibration_figures.py --maps-only   # the disparity figure only (1-2 minutes)

The disparity maps are the warp stage's measurement (joint judge, affine warp, bias subtracted) of the
distorted cameras and of the self-calibrated ones; the true injected displacement is drawn beside.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from reconstruction import ConicalSheetPhantom, Grid, quality, reconstruct  # noqa: E402
from reconstruction.self_calibration.correction import CorrectedCamera, ImageCorrection  # noqa: E402
from reconstruction.self_calibration.self_calibrate import (  # noqa: E402
    SelfCalibrationSettings,
    judge_reprojections,
    judge_warps,
    self_calibrate,
    warp_map,
)
from sim.render import render  # noqa: E402
from tests.recon_setup import arc_cameras  # noqa: E402

GRID = Grid(x_mm=(-3, 3), y_mm=(-3.5, 3.5), z_mm=(-3, 3), voxels_per_mm=8)
SHIFTS_PX = (0.0, 0.5, 1.0, 2.0, 3.0)
SHIFTED_VIEW = 8
# the tests' distortion (tests/test_self_calibration.py): up to 1.7-2.1 px over the flame at scale 1
DISTORTIONS = {
    1: [[0.5, -0.3], [3.0, 0.5], [-1.0, 2.5]],
    4: [[-0.8, 0.4], [-2.0, 1.0], [1.5, -2.0]],
    7: [[1.0, 0.6], [1.0, -2.5], [2.0, 1.5]],
}
DISTORTION_SCALES = (0.0, 0.5, 1.0)
MAP_VIEW = 7


def q_of(images, cams, truth):
    return quality(reconstruct(images, cams, GRID, method="mart", iterations=5, progress=False), truth)


def shifted(cams, shift_px):
    out = list(cams)
    out[SHIFTED_VIEW] = CorrectedCamera(
        cams[SHIFTED_VIEW], ImageCorrection.shift(cams[SHIFTED_VIEW].image_shape, shift_px, 0.0)
    )
    return out


def distorted(cams, scale):
    out = list(cams)
    for k, coeffs in DISTORTIONS.items():
        out[k] = CorrectedCamera(cams[k], ImageCorrection(1, scale * np.array(coeffs), (99.5, 99.5), 100.0))
    return out


def camera_errors(cams, truth_cams, points):
    return [
        float(np.linalg.norm(c.project(points) - t.project(points), axis=1).max())
        for c, t in zip(cams, truth_cams, strict=True)
    ]


def run_case(label, images, bad, cams, truth, points):
    t0 = time.perf_counter()
    result = self_calibrate(images, bad, GRID)
    elapsed = time.perf_counter() - t0
    q_bad, q_fixed = q_of(images, bad, truth), q_of(images, result.cameras, truth)
    before = camera_errors(bad, cams, points)
    after = camera_errors(result.cameras, cams, points)
    print(
        f"{label}: Q {q_bad:.4f} -> {q_fixed:.4f}; {result.rounds} rounds, {elapsed:.0f} s; {result.stop_reason}"
    )
    print(f"    camera error over the flame (max px) before {np.round(before, 2).tolist()}")
    print(f"    after {np.round(after, 3).tolist()}")
    print(
        f"    disparity after (px) {np.round([c.record['disparity_after_px'] for c in result.cameras], 3).tolist()}"
    )
    return q_bad, q_fixed, result, max(before)


def warp_stage_maps(images, cams):
    """Every view's disparity map as the warp stage measures it (joint judge, affine, bias subtracted)."""
    st = SelfCalibrationSettings().stages()[1]
    reprojections, _ = judge_reprojections(images, cams, GRID, st)
    warps = judge_warps(images, reprojections, cams, GRID, st)
    return [warp_map(images[k], warps[k]) for k in range(len(cams))]


def main() -> None:
    maps_only = "--maps-only" in sys.argv[1:]
    out_dir = ROOT / "docs" / "img"
    out_dir.mkdir(parents=True, exist_ok=True)
    truth = ConicalSheetPhantom().scaled(0.5).sample(GRID)
    cams = arc_cameras(9, 120.0, image_shape=(200, 200))
    images = render(truth, GRID, cams)
    idx = np.argwhere(truth > 0.2 * truth.max())[::20]
    points = np.asarray(GRID.origin_mm) + (idx + 0.5) * GRID.spacing_mm
    q_perfect = q_of(images, cams, truth)
    print(f"Q with perfect cameras: {q_perfect:.4f}")
    shift_rows, smooth_rows, smooth_results = [], [], {}
    for shift in () if maps_only else SHIFTS_PX:
        q_bad, q_fixed, _, _ = run_case(
            f"shift {shift:.1f} px of view {SHIFTED_VIEW + 1}",
            images,
            shifted(cams, shift),
            cams,
            truth,
            points,
        )
        shift_rows.append((shift, q_bad, q_fixed))
    for scale in (1.0,) if maps_only else DISTORTION_SCALES:
        q_bad, q_fixed, result, worst = run_case(
            f"smooth distortion x{scale:.1f} of views 2, 5, 8",
            images,
            distorted(cams, scale),
            cams,
            truth,
            points,
        )
        smooth_rows.append((worst, q_bad, q_fixed))
        smooth_results[scale] = result

    if not maps_only:
        q_figure(out_dir, q_perfect, shift_rows, smooth_rows)
    result = smooth_results[1.0]
    bad = distorted(cams, 1.0)
    before, after = warp_stage_maps(images, bad), warp_stage_maps(images, result.cameras)
    dmap = before[MAP_VIEW]
    truth_d = bad[MAP_VIEW].correction.displacement(dmap.centres_px)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, label, d in (
        (axes[0], "before", dmap.disparity_px),
        (axes[1], "after", after[MAP_VIEW].disparity_px),
    ):
        ax.imshow(images[MAP_VIEW], cmap="gray")  # rows down: an arrow's v component points down
        centres = dmap.centres_px if label == "before" else after[MAP_VIEW].centres_px
        if label == "before":
            ax.quiver(
                centres[:, 0],
                centres[:, 1],
                -truth_d[:, 0],
                -truth_d[:, 1],
                color="tab:cyan",
                angles="xy",
                scale_units="xy",
                scale=0.1,
                label="injected error (to undo)",
            )
        ax.quiver(
            centres[:, 0],
            centres[:, 1],
            d[:, 0],
            d[:, 1],
            color="tab:red",
            angles="xy",
            scale_units="xy",
            scale=0.1,
            label="measured disparity",
        )
        norm = np.linalg.norm(d, axis=1)
        ax.set_title(
            f"view {MAP_VIEW + 1} {label}: disparity (arrows x10)\n"
            f"RMS {np.sqrt(np.mean(norm**2)):.2f} px, largest {norm.max():.2f} px"
        )
        ax.set_xlim(50, 150)
        ax.set_ylim(140, 60)
        if label == "before":
            ax.legend(loc="lower left", fontsize=7)
    k = np.arange(len(cams))
    axes[2].bar(k - 0.2, [m.rms_px() for m in before], 0.4, label="before")
    axes[2].bar(k + 0.2, [m.rms_px() for m in after], 0.4, label="after")
    axes[2].set_xticks(k, [str(i + 1) for i in k])
    axes[2].set_xlabel("view (2, 5, 8 distorted)")
    axes[2].set_ylabel("disparity RMS over the flame (px, warp stage)")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(out_dir / "self-calibration-disparity.png", dpi=110)
    print("wrote", out_dir / "self-calibration-disparity.png")
    print(
        f"view {MAP_VIEW + 1} warp-stage disparity RMS before {before[MAP_VIEW].rms_px():.3f} px, after "
        f"{after[MAP_VIEW].rms_px():.3f} px; every view before {np.round([m.rms_px() for m in before], 3).tolist()}, "
        f"after {np.round([m.rms_px() for m in after], 3).tolist()}"
    )


def q_figure(out_dir, q_perfect, shift_rows, smooth_rows) -> None:
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.axhline(q_perfect, color="0.6", ls=":", label="perfect cameras")
    for rows, name, marker in (
        (np.array(shift_rows), f"shift of view {SHIFTED_VIEW + 1}", "o"),
        (np.array(smooth_rows), "smooth distortion of views 2, 5, 8", "^"),
    ):
        (line,) = ax.plot(rows[:, 0], rows[:, 1], marker + "--", label=f"{name}")
        ax.plot(
            rows[:, 0], rows[:, 2], marker + "-", color=line.get_color(), label=f"{name}, self-calibrated"
        )
    ax.set_xlabel("injected calibration error (px, largest over the flame)")
    ax.set_ylabel("Q (MART, 5 iterations)")
    ax.set_title("Thesis fig. 3.7 with self-calibration (9 views, 120 deg)")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "self-calibration-q.png", dpi=120)
    print("wrote", out_dir / "self-calibration-q.png")


if __name__ == "__main__":
    main()
