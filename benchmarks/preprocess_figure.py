"""The README picture of pre-processing: raw, corrected and defect-free image of one view side by side.

The reference phantom (thesis phantom set-up) seen from theta = 20 degrees, scaled to a 3000-count peak,
recorded through a simulated camera with every defect of ``sim.camera_defects`` (32 frames), then
corrected by the full chain with inputs fitted to that camera's dark, background and flat stacks.

    python benchmarks/preprocess_figure.py [--out preprocess.png]

It writes ``preprocess.png`` in the current folder; ``--out docs/img/preprocess.png`` replaces the
README's figure (a tracked file) and is never the default.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import PowerNorm  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reconstruction import Grid, PinholeCamera, reference_phantom  # noqa: E402
from reconstruction.preprocess import (  # noqa: E402
    CorrectionChain,
    CorrectionInputs,
    PreprocessConfig,
    corrected_bin_images,
    fit_response,
)
from sim.camera_defects import CameraDefects  # noqa: E402
from sim.render import render  # noqa: E402

LEVELS = np.array([300.0, 800.0, 1400.0, 2000.0, 2700.0, 3400.0, 4000.0])
SHAPE = (400, 400)


def images() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(defect-free, raw mean, corrected, RMS error / peak) of one view."""
    grid = Grid(x_mm=(-6, 6), y_mm=(-7, 7), z_mm=(-6, 6), voxels_per_mm=8)
    theta = np.radians(20.0)
    camera = PinholeCamera.look_at(
        (1000 * np.sin(theta), 0.0, 1000 * np.cos(theta)),
        (0.0, 0.0, 0.0),
        focal_length_mm=30.0,
        pixel_pitch_mm=0.0025,
        image_shape=SHAPE,
        principal_point_px=(200, 200),
    )
    clean = render(reference_phantom(grid), grid, [camera])[0]
    clean = clean * (3000.0 / clean.max())
    defects = CameraDefects(SHAPE, seed=20)
    frames = defects.apply(np.broadcast_to(clean, (32, *SHAPE)))
    dark = defects.dark_stack(32).mean(axis=0)
    raw_flats = np.stack([s.mean(axis=0) for s in defects.flat_stacks(LEVELS, 8)])
    response = fit_response(raw_flats - dark, LEVELS / LEVELS.max(), valid=raw_flats < 0.97 * 4095)
    inputs = CorrectionInputs(
        dark=dark, background=defects.background_stack(32).mean(axis=0), response=response
    )
    corrected = corrected_bin_images(frames, CorrectionChain(PreprocessConfig(), inputs))[0].images[0]
    error = float(np.sqrt(np.mean((corrected - clean) ** 2)) / clean.max())
    return clean, frames.mean(axis=0), corrected, error


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=Path("preprocess.png"))
    args = parser.parse_args()
    clean, raw, corrected, error = images()
    fig, axes = plt.subplots(
        1, 4, figsize=(16, 4.4), constrained_layout=True, gridspec_kw={"width_ratios": [1, 1, 1, 1.3]}
    )
    panels = (
        (raw, "raw (mean of 32 frames)"),
        (corrected, f"corrected (RMS error {100 * error:.3f} % of max)"),
        (clean, "defect-free"),
    )
    norm = PowerNorm(gamma=0.35, vmin=0, vmax=3200)  # a low gamma shows the dark, glow and bad pixels
    row = int(np.argmax(clean.max(axis=1)))
    for ax, (image, title) in zip(axes[:3], panels, strict=True):
        shown = ax.imshow(image, cmap="inferno", norm=norm)
        ax.axhline(row, color="c", lw=0.6, ls=":")
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(shown, ax=axes[:3], shrink=0.8, label="counts (gamma 0.35)")
    for image, label, style in (
        (raw, "raw", "C0"),
        (corrected, "corrected", "C3"),
        (clean, "defect-free", "k:"),
    ):
        axes[3].plot(image[row], style, label=label, lw=1.2)
    axes[3].set_title(f"row {row}")
    axes[3].set_xlabel("column (px)")
    axes[3].set_ylabel("counts")
    axes[3].legend()
    fig.suptitle(
        "Reference phantom, view theta = 20 deg: dark, glow, vignetting, non-linearity, hot/dead pixels"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}; corrected RMS error {100 * error:.3f} % of the image maximum")


if __name__ == "__main__":
    main()
