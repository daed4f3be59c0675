"""Figures of docs/self-calibration.md: a disparity map before/after, and Q against injected error.

The thesis's figure 3.7 (Q against a calibration shift of one view) with the fix added: the reduced
test set-up (half-scale reference phantom, 48 x 56 x 48 voxels, 9 pinhole views over 120 degrees,
200 x 200 px, images by sim.render), view 8 (the last one MART processes) shifted in u by 0..3 px,
reconstructed by MART (5 iterations) with the shifted cameras and with the self-calibrated ones.

    python benchmarks/self_calibration_figures.py      # about 3-4 minutes on two shared cores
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
from reconstruction.self_calibration.disparity import DisparitySettings, measure_disparity  # noqa: E402
from reconstruction.self_calibration.self_calibrate import (  # noqa: E402
    judge_reprojections,
    self_calibrate,
)
from sim.render import render  # noqa: E402
from tests.recon_setup import arc_cameras  # noqa: E402

GRID = Grid(x_mm=(-3, 3), y_mm=(-3.5, 3.5), z_mm=(-3, 3), voxels_per_mm=8)
SHIFTS_PX = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0)
BAD_VIEW = 8
MAP_WINDOWS = DisparitySettings(window_px=32, step_px=16, min_signal_fraction=0.15)


def shifted(cams, shift_px):
    out = list(cams)
    out[BAD_VIEW] = CorrectedCamera(cams[BAD_VIEW], ImageCorrection.shift(cams[BAD_VIEW].image_shape, shift_px, 0.0))
    return out


def q_of(images, cams, truth):
    return quality(reconstruct(images, cams, GRID, method="mart", iterations=5, progress=False), truth)


def main() -> None:
    out_dir = ROOT / "docs" / "img"
    out_dir.mkdir(parents=True, exist_ok=True)
    truth = ConicalSheetPhantom().scaled(0.5).sample(GRID)
    cams = arc_cameras(9, 120.0, image_shape=(200, 200))
    images = render(truth, GRID, cams)
    q_perfect = q_of(images, cams, truth)
    print(f"Q with perfect cameras: {q_perfect:.4f}")
    rows, results = [], {}
    for shift in SHIFTS_PX:
        bad = shifted(cams, shift)
        t0 = time.perf_counter()
        result = self_calibrate(images, bad, GRID)
        elapsed = time.perf_counter() - t0
        q_bad, q_fixed = q_of(images, bad, truth), q_of(images, result.cameras, truth)
        results[shift] = result
        err = result.cameras[BAD_VIEW].project(np.zeros((1, 3))) - cams[BAD_VIEW].project(np.zeros((1, 3)))
        rows.append((shift, q_bad, q_fixed))
        print(f"shift {shift:3.1f} px: Q {q_bad:.4f} -> {q_fixed:.4f} (rounds {result.rounds}, {elapsed:.0f} s); "
              f"view {BAD_VIEW} disparity {result.history[0][BAD_VIEW]:.3f} -> {result.history[-1][BAD_VIEW]:.3f} px, "
              f"camera error left {np.round(err[0], 3).tolist()} px; {result.stop_reason}")

    rows = np.array(rows)
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.axhline(q_perfect, color="0.6", ls=":", label="perfect cameras")
    ax.plot(rows[:, 0], rows[:, 1], "o-", label=f"view {BAD_VIEW + 1} shifted (MART, last view)")
    ax.plot(rows[:, 0], rows[:, 2], "s-", label="after self-calibration")
    ax.set_xlabel("calibration shift of one view (px)")
    ax.set_ylabel("Q")
    ax.set_title("Thesis fig. 3.7 with self-calibration (9 views, 120 deg)")
    ax.legend(loc="lower left")
    fig.tight_layout()
    fig.savefig(out_dir / "self-calibration-q.png", dpi=120)

    # disparity map of the shifted view (windows of 32 px), before and after, for a 2 px shift
    result = results[2.0]
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    for ax, label, cameras in ((axes[0], "before", shifted(cams, 2.0)), (axes[1], "after", result.cameras)):
        reprojections, _ = judge_reprojections(images, cameras, GRID, result.settings)
        dmap = measure_disparity(images[BAD_VIEW], reprojections[BAD_VIEW], MAP_WINDOWS)
        ax.imshow(images[BAD_VIEW], cmap="gray")
        ax.quiver(dmap.centres_px[:, 0], dmap.centres_px[:, 1], dmap.disparity_px[:, 0], -dmap.disparity_px[:, 1],
                  color="tab:red", angles="xy", scale_units="xy", scale=0.2)
        ax.set_title(f"view {BAD_VIEW + 1} {label}: window disparities (arrows x5)\n"
                     f"median du = {np.median(dmap.disparity_px[:, 0]):+.2f} px")
        ax.set_xlim(40, 160)
        ax.set_ylim(160, 40)
    k = np.arange(len(cams))
    axes[2].bar(k - 0.2, result.history[0], 0.4, label="before")
    axes[2].bar(k + 0.2, result.history[-1], 0.4, label="after")
    axes[2].set_xticks(k, [str(i + 1) for i in k])
    axes[2].set_xlabel("view")
    axes[2].set_ylabel("disparity (px, whole image, leave-one-out)")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(out_dir / "self-calibration-disparity.png", dpi=110)
    print("wrote", out_dir / "self-calibration-q.png", "and", out_dir / "self-calibration-disparity.png")


if __name__ == "__main__":
    main()
