"""Output of the diagnostics: CSV tables, PNG figures (matplotlib, Agg) and a short markdown summary."""

from __future__ import annotations

import csv
from collections.abc import Iterable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from reconstruction.calib_diagnostics.depth_of_field import DepthOfField  # noqa: E402
from reconstruction.calib_diagnostics.refraction import DisplacementMap, OrderResidual  # noqa: E402
from reconstruction.calib_diagnostics.repeatability import RepeatabilityResult  # noqa: E402
from reconstruction.calib_diagnostics.sharpness import SharpnessMap  # noqa: E402
from reconstruction.calibration.plate import PLANE_NAMES  # noqa: E402


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence]) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in row])
    return path


def write_summary(path: Path, title: str, lines: Sequence[str]) -> Path:
    path.write_text(f"# {title}\n\n" + "\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------------------------------------ repeatability
def repeatability_outputs(result: RepeatabilityResult, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    rows = [
        (PLANE_NAMES[p], int(r), int(c), *lm[:2], *mp, *sp, *sm, *rm)
        for p, r, c, lm, mp, sp, sm, rm in zip(
            result.plane,
            result.row,
            result.col,
            result.local_mm,
            result.mean_px,
            result.sigma_px,
            result.sigma_mm,
            result.repositioning_sigma_mm,
            strict=True,
        )
    ]
    files = [
        write_csv(
            out / "repeatability_dots.csv",
            [
                "plane",
                "row",
                "col",
                "x_mm",
                "y_mm",
                "mean_u_px",
                "mean_v_px",
                "sigma_u_px",
                "sigma_v_px",
                "sigma_r_px",
                "sigma_x_mm",
                "sigma_y_mm",
                "sigma_r_mm",
                "repositioning_sigma_x_mm",
                "repositioning_sigma_y_mm",
                "repositioning_sigma_r_mm",
            ],
            rows,
        )
    ]
    fig, ax = plt.subplots(figsize=(5, 5))
    d = result.deviations_px.reshape(-1, 2)
    ax.scatter(d[:, 0], d[:, 1], s=3, alpha=0.5)
    ax.set_xlabel("u - mean u (px)")
    ax.set_ylabel("v - mean v (px)")
    ax.set_aspect("equal")
    ax.set_title(f"dot positions in {result.n_images} placements against their means")
    fig.tight_layout()
    fig.savefig(out / "repeatability_deviations.png", dpi=120)
    plt.close(fig)
    files.append(out / "repeatability_deviations.png")

    fig, ax = plt.subplots(figsize=(6, 5))
    x, y = result.local_mm[:, 0], result.local_mm[:, 1]
    if len(x) >= 4:
        cs = ax.tricontourf(x, y, result.sigma_mm[:, 2], levels=12, cmap="viridis")
        fig.colorbar(cs, ax=ax, label="sigma_r (mm)")
    ax.plot(x, y, "k.", ms=3)
    ax.set_xlabel("plate x (mm)")
    ax.set_ylabel("plate y (mm)")
    ax.set_aspect("equal")
    ax.set_title("sigma_r of the dot positions over the plate")
    fig.tight_layout()
    fig.savefig(out / "repeatability_sigma_r.png", dpi=120)
    plt.close(fig)
    files.append(out / "repeatability_sigma_r.png")

    s = result.summary()
    verdict = (
        "The plate's repositioning dominates the scatter."
        if s["dominant"] == "repositioning"
        else "The dot detection dominates the scatter: the repositioning is at or below the detector's "
        "precision (the thesis's conclusion in 5.1)."
    )
    files.append(
        write_summary(
            out / "repeatability.md",
            "Plate repositioning precision",
            [
                f"- images: {s['images']}, dots found in all of them: {s['dots']}",
                f"- median sigma_r of the dot positions: {s['sigma_r_px_median']:.4f} px = "
                f"{s['sigma_r_mm_median']:.4f} mm",
                f"- repositioning sigma (rigid plate motion): x {s['repositioning_sigma_x_mm']:.4f} mm, "
                f"y {s['repositioning_sigma_y_mm']:.4f} mm",
                f"- detector noise floor: {s['detector_noise_px']:.4f} px = {s['detector_noise_mm']:.4f} mm "
                "per coordinate",
                "",
                verdict,
                "",
                "Files: repeatability_dots.csv, repeatability_deviations.png, repeatability_sigma_r.png",
            ],
        )
    )
    return files


# ------------------------------------------------------------------------------------------ refraction
def refraction_outputs(
    maps: Sequence[DisplacementMap],
    residuals: Sequence[OrderResidual],
    out: Path,
    image_shape,
    arrow_scale: float = 4.0,
) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    rows = [
        (m.view_angle_deg, *p, *d) for m in maps for p, d in zip(m.without_px, m.displacement_px, strict=True)
    ]
    files = [
        write_csv(
            out / "refraction_displacements.csv", ["view_angle_deg", "u_px", "v_px", "du_px", "dv_px"], rows
        )
    ]
    files.append(
        write_csv(
            out / "refraction_orders.csv",
            [
                "view_angle_deg",
                "enclosure",
                "order",
                "fit_rms_px",
                "inside_plate_rms_px",
                "outside_plate_rms_px",
                "refused",
            ],
            [
                (
                    r.view_angle_deg,
                    r.enclosure,
                    r.order,
                    r.fit_rms_px,
                    r.inside_rms_px,
                    r.outside_rms_px,
                    r.refused,
                )
                for r in residuals
            ],
        )
    )
    rows_px, cols_px = image_shape
    fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 3.2), squeeze=False)
    for ax, m in zip(axes[0], maps, strict=True):
        ax.add_patch(plt.Rectangle((0, 0), cols_px, rows_px, color="0.85", zorder=0))
        ax.add_patch(plt.Polygon(m.hull_px, color="white", zorder=1))
        ax.quiver(
            m.without_px[:, 0],
            m.without_px[:, 1],
            arrow_scale * m.displacement_px[:, 0],
            arrow_scale * m.displacement_px[:, 1],
            color="red",
            angles="xy",
            scale_units="xy",
            scale=1,
            width=0.004,
            zorder=3,
        )
        ax.plot(m.without_px[:, 0], m.without_px[:, 1], "k.", ms=2, zorder=2)
        ax.set_xlim(0, cols_px)
        ax.set_ylim(rows_px, 0)
        ax.set_aspect("equal")
        ax.set_xlabel("image column u (px)")
        ax.set_ylabel("image row v (px)")
        ax.set_title(f"theta = {m.view_angle_deg:+g} deg, RMS {m.rms_px:.2f} px")
    fig.suptitle(
        f"dot displacement by the enclosure (arrows x{arrow_scale:g}); grey: outside the plate "
        "(extrapolation)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out / "refraction_arrows.png", dpi=120)
    plt.close(fig)
    files.append(out / "refraction_arrows.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    for enclosure, style in ((True, "-o"), (False, "--s")):
        for order in sorted({r.order for r in residuals}):
            pts = sorted(
                (r.view_angle_deg, r.fit_rms_px, r.outside_rms_px)
                for r in residuals
                if r.order == order and r.enclosure == enclosure
            )
            if not pts:
                continue
            a, fit, outside = np.array(pts).T
            label = f"order {order}, {'with' if enclosure else 'without'} glass"
            line = ax.plot(a, fit, style, label=label + " (fit on dots)")[0]
            if np.isfinite(outside).any():
                ax.plot(a, outside, ":", color=line.get_color(), label=label + " (outside plate)")
    ax.set_yscale("log")
    ax.set_xlabel("view angle theta (deg)")
    ax.set_ylabel("RMS error (px)")
    ax.legend(fontsize=6)
    ax.set_title("polynomial calibration against view angle")
    fig.tight_layout()
    fig.savefig(out / "refraction_orders.png", dpi=120)
    plt.close(fig)
    files.append(out / "refraction_orders.png")
    lines = [
        f"- theta = {m.view_angle_deg:+g} deg: {len(m.without_px)} dots, displacement RMS {m.rms_px:.3f} "
        f"px, max {np.max(np.linalg.norm(m.displacement_px, axis=1)):.3f} px"
        for m in maps
    ]
    lines += [
        "",
        "| theta | glass | order | fit RMS px | inside plate px | outside plate px |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {r.view_angle_deg:+g} | {'yes' if r.enclosure else 'no'} | {r.order} | "
        f"{'refused' if r.refused else f'{r.fit_rms_px:.4f}'} | {r.inside_rms_px:.4f} | "
        f"{r.outside_rms_px:.4f} |"
        for r in residuals
    ]
    files.append(write_summary(out / "refraction.md", "Refraction through the enclosure", lines))
    return files


# ------------------------------------------------------------------------------------------ two orientations
def two_orientation_figure(
    angles_deg: Sequence[float],
    fit_rms_px: Sequence[float],
    volume_rms_px: Sequence[float],
    single_rms_px: Sequence[float],
    out: Path,
) -> Path:
    """Each view's calibration error against its view angle: the fit on the dots, and (when the truth is
    known) the accuracy over the volume with two orientations and with the main plate alone."""
    fig, ax = plt.subplots(figsize=(6, 4))
    a = np.asarray(angles_deg, dtype=float)
    for values, style, label in (
        (fit_rms_px, "o", "fit residual on the dots"),
        (volume_rms_px, "s", "over the volume, two orientations"),
        (single_rms_px, "x", "over the volume, main plate only"),
    ):
        v = np.asarray(values, dtype=float)
        if np.isfinite(v).any():
            ax.plot(a[np.isfinite(v)], v[np.isfinite(v)], style, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("view angle theta (deg)")
    ax.set_ylabel("RMS reprojection error (px)")
    ax.set_title("two-orientation calibration: error per view")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "two_orientation.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ------------------------------------------------------------------------------------------ blur
def blur_outputs(maps: Sequence[SharpnessMap], out: Path, image_shape) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    rows = [
        (m.image_name, *c, s, sp, bool(ok))
        for m in maps
        for c, s, sp, ok in zip(m.centres_px, m.sigma_px, m.spacing_px, m.sharp, strict=True)
    ]
    files = [
        write_csv(
            out / "blur_dots.csv", ["image", "u_px", "v_px", "edge_sigma_px", "spacing_px", "sharp"], rows
        )
    ]
    fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 3.2), squeeze=False)
    vmax = max(float(np.max(m.sigma_px)) for m in maps)
    for ax, m in zip(axes[0], maps, strict=True):
        sc = ax.scatter(
            m.centres_px[:, 0], m.centres_px[:, 1], c=m.sigma_px, s=18, cmap="magma_r", vmin=0, vmax=vmax
        )
        bad = ~m.sharp
        ax.plot(m.centres_px[bad, 0], m.centres_px[bad, 1], "bx", ms=6)
        ax.set_xlim(0, image_shape[1])
        ax.set_ylim(image_shape[0], 0)
        ax.set_aspect("equal")
        ax.set_title(f"{m.image_name}: {'FAIL predicted' if m.predicted_to_fail else 'ok'}", fontsize=8)
        fig.colorbar(sc, ax=ax, label="edge sigma (px)")
    fig.tight_layout()
    fig.savefig(out / "blur_map.png", dpi=120)
    plt.close(fig)
    files.append(out / "blur_map.png")
    lines = [
        "| image | dots | sharp | median sigma px | max sigma px | prediction |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for m in maps:
        s = m.summary()
        lines.append(
            f"| {s['image']} | {s['dots']} | {s['sharp_dots']} | {s['sigma_px_median']:.2f} | "
            f"{s['sigma_px_max']:.2f} | {'will fail' if s['predicted_to_fail'] else 'ok'} |"
        )
    files.append(write_summary(out / "blur.md", "Depth of field: blur of the calibration dots", lines))
    return files


def dof_outputs(dof: DepthOfField, out: Path) -> list[Path]:
    """Blur against depth of a traverse, with the fitted thin-lens curve."""
    files = [
        write_csv(
            out / "depth_of_field.csv",
            ["offset_mm", "median_edge_sigma_px", "fitted_sigma_px"],
            [
                (float(d), float(s), float(dof.sigma_at(d)))
                for d, s in zip(dof.offsets_mm, dof.sigma_px, strict=True)
            ],
        )
    ]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(dof.offsets_mm, dof.sigma_px, "o", label="median edge sigma")
    d = np.linspace(dof.offsets_mm.min(), dof.offsets_mm.max(), 100)
    ax.plot(d, dof.sigma_at(d), "-", label=f"sqrt(s0^2 + (k (d - d0))^2), k = {dof.k_px_per_mm:.3f} px/mm")
    ax.set_xlabel("plate offset along the view (mm)")
    ax.set_ylabel("blur sigma (px)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "depth_of_field.png", dpi=120)
    plt.close(fig)
    files.append(out / "depth_of_field.png")
    with open(out / "blur.md", "a") as f:
        f.write(
            f"\nDepth of field from the traverse: in-focus blur {dof.sigma0_px:.2f} px, growing "
            f"{dof.k_px_per_mm:.4f} px per mm off focus (focus at {dof.focus_mm:+.1f} mm); the blur stays "
            f"below 2 px over {dof.depth_of_field_mm(2.0):.0f} mm.\n"
        )
    return files  # blur.md, which it extends, is listed by blur_outputs
