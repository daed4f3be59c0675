"""The pipeline's figures (PNG, matplotlib Agg), after the thesis's chapter 5.

- ``pressure_sr.png`` (5.6): the sensors' pressure traces over a few cycles and the spin ratio over time;
- ``phase_slices_xy.png`` (5.9): XY slices at Z = 0 of every phase volume;
- ``phase_overhead.png`` (5.10): each phase volume summed along Y (seen from above);
- ``symmetry.png`` (5.11): left (X < 0) and right (X > 0) heat release against phase;
- ``mean_slices.png`` (5.5): slices of the mean volume.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from reconstruction.grid import Grid  # noqa: E402

DPI = 90


def _extent(grid: Grid, a: int, b: int) -> list[float]:
    lo = np.asarray(grid.origin_mm)
    hi = lo + np.asarray(grid.shape) * grid.spacing_mm
    return [lo[a], hi[a], lo[b], hi[b]]


def _grid_of_panels(n: int) -> tuple[int, int]:
    cols = min(n, 6)
    return int(np.ceil(n / cols)), cols


def pressure_and_spin_ratio(path: Path, snippet_pa, sample_rate_hz, names, time_s, spin_ratio, title) -> Path:
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5))
    t_ms = np.arange(snippet_pa.shape[0]) / sample_rate_hz * 1e3
    for k, name in enumerate(names):
        ax1.plot(t_ms, snippet_pa[:, k], lw=1, label=name)
    ax1.set(xlabel="t (ms, DAQ samples)", ylabel="p (Pa)", title=title)
    ax1.legend(loc="upper right", fontsize=8)
    ax2.plot(time_s, spin_ratio, ".-", ms=3)
    ax2.axhline(0, color="0.6", lw=0.8)
    ax2.set(xlabel="t (s)", ylabel="SR", ylim=(-1.05, 1.05))
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.1, top=0.93, hspace=0.35)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _phase_panels(path: Path, images: list[np.ndarray], extent, labels, xlabel, ylabel, title) -> Path:
    rows, cols = _grid_of_panels(len(images))
    fig, axes = plt.subplots(rows, cols, figsize=(2.1 * cols, 2.4 * rows), squeeze=False)
    vmax = max(float(np.nanmax(im)) for im in images) or 1.0
    for ax in axes.ravel():
        ax.axis("off")
    shown = None
    for ax, im, label in zip(axes.ravel(), images, labels, strict=False):
        shown = ax.imshow(im, origin="lower", extent=extent, vmin=0, vmax=vmax, cmap="inferno")
        ax.set_title(label, fontsize=8)
        ax.axis("on")
        ax.tick_params(labelsize=6)
        ax.set_xlabel(xlabel, fontsize=6, labelpad=1)
        ax.set_ylabel(ylabel, fontsize=6, labelpad=1)
    fig.suptitle(title)
    fig.subplots_adjust(left=0.06, right=0.88, bottom=0.1, top=0.86, wspace=0.45, hspace=0.6)
    bar = fig.colorbar(shown, cax=fig.add_axes((0.9, 0.12, 0.015, 0.7)))
    bar.set_label("emission (reconstruction units, one scale for all panels)", fontsize=7)
    bar.ax.tick_params(labelsize=6)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def phase_slices_xy(path: Path, grid: Grid, volumes: np.ndarray, labels: list[str]) -> Path:
    iz = int(np.argmin(np.abs(grid.axis_mm(2))))
    images = [v[:, :, iz].T for v in volumes]
    return _phase_panels(path, images, _extent(grid, 0, 1), labels, "X (mm)", "Y (mm)", "XY slices at Z = 0")


def phase_overhead(path: Path, grid: Grid, volumes: np.ndarray, labels: list[str]) -> Path:
    images = [v.sum(axis=1).T for v in volumes]
    return _phase_panels(path, images, _extent(grid, 0, 2), labels, "X (mm)", "Z (mm)", "summed along Y")


def symmetry(path: Path, phase_deg: np.ndarray, left: np.ndarray, right: np.ndarray) -> Path:
    fig, ax = plt.subplots(figsize=(6, 3.5))
    scale = np.nanmean(np.r_[left, right])
    ax.plot(phase_deg, left / scale, "o-", label="left (X < 0)")
    ax.plot(phase_deg, right / scale, "s-", label="right (X > 0)")
    ax.set(xlabel="phase (deg)", ylabel="heat release / mean", title="left/right heat release")
    ax.legend()
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.15, top=0.9)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def mean_slices(path: Path, grid: Grid, volume: np.ndarray) -> Path:
    ix = int(np.argmin(np.abs(grid.axis_mm(0))))
    iz = int(np.argmin(np.abs(grid.axis_mm(2))))
    y = grid.axis_mm(1)
    heights = np.quantile(y, [0.25, 0.5, 0.75])
    fig, axes = plt.subplots(1, 5, figsize=(13, 3))
    vmax = float(volume.max()) or 1.0
    panels = [(volume[:, :, iz].T, _extent(grid, 0, 1), "XY at Z = 0", "X", "Y"),
              (volume[ix, :, :].T, _extent(grid, 2, 1), "ZY at X = 0", "Z", "Y")]  # fmt: skip
    for h in heights:
        iy = int(np.argmin(np.abs(y - h)))
        panels.append((volume[:, iy, :].T, _extent(grid, 0, 2), f"XZ at Y = {y[iy]:.1f}", "X", "Z"))
    for ax, (im, extent, title, xl, yl) in zip(axes, panels, strict=True):
        ax.imshow(im, origin="lower", extent=extent, vmin=0, vmax=vmax, cmap="inferno")
        ax.set(title=title, xlabel=f"{xl} (mm)", ylabel=f"{yl} (mm)")
    fig.suptitle("mean volume")
    fig.subplots_adjust(left=0.04, right=0.99, bottom=0.17, top=0.82, wspace=0.4)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
