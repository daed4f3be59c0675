"""One case of a study: a phantom, a camera arc, an optional error in one view, a reconstruction, its Q.

A :class:`Case` is plain data (it crosses process boundaries); :func:`run_case` evaluates it from the
scene files (phantom volumes and rendered images) that :mod:`.runner` prepared in ``scene_dir``.

Errors a case can put in one view (views numbered 1..N as in the thesis):

- reflection (thesis 3.1.3): a uniform strip ``strip_rows x strip_cols`` px centred on the view's
  intensity centroid, carrying ``reflection_fraction`` of the image's sum;
- calibration shift (3.1.4): the view's image moved by ``shift_px`` along ``shift_direction_deg``
  (0 = +u, 90 = up), bilinear, i.e. a uniform error in that view's calibration.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.ndimage

from ctc.studies.phantom_study.config import StudyConfig
from ctc.studies.phantom_study.errors import StudyError
from ctc.studies.phantom_study.scene import (
    ImageKey,
    arc_angles_deg,
    arc_cameras,
    camera_at,
    rig_optics,
    study_grid,
    truth_path,
)
from foundation.errors import CtcError
from reconstruction.quality import quality
from reconstruction.reconstruct import reconstruct

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Case:
    """One reconstruction to run and score; ``params`` are the study's swept values (CSV columns)."""

    study: str
    phantom: str
    beta_deg: float
    views: int
    method: str
    iterations: int
    relaxation: float
    params: tuple[tuple[str, object], ...] = ()
    rig: str = "phantom"
    camera_model: str = "pinhole"
    reflection_view: int | None = None
    reflection_fraction: float = 0.0
    shift_view: int | None = None
    shift_px: float = 0.0
    shift_direction_deg: float = 0.0
    view_order: tuple[int, ...] | None = None  # 1-based processing order; None: 1..N
    keep_slice: bool = False

    @property
    def cost(self) -> float:
        """A rough relative cost (view updates), to schedule long cases first."""
        calibration = 30 * self.views if self.camera_model != "pinhole" else 0
        return self.views * (2 + self.iterations) + calibration

    def image_keys(self) -> list[ImageKey]:
        return [ImageKey.of(self.rig, self.phantom, a) for a in arc_angles_deg(self.beta_deg, self.views)]


@dataclass
class CaseResult:
    case: Case
    row: dict
    slices: dict[str, np.ndarray] = field(default_factory=dict)


def add_reflection(image: np.ndarray, fraction: float, rows: int, cols: int) -> np.ndarray:
    """``image`` plus a uniform ``rows x cols`` strip centred on its intensity centroid, of ``fraction`` of its sum."""
    out = np.array(image, dtype=np.float32, copy=True)
    positive = np.clip(out, 0.0, None)
    total = float(positive.sum())
    if total <= 0 or fraction == 0:
        return out
    r_idx, c_idx = np.indices(out.shape)
    rc = float((positive * r_idx).sum() / total)
    cc = float((positive * c_idx).sum() / total)
    r0 = int(np.floor(rc - (rows - 1) / 2.0 + 0.5))  # the strip's centre pixel (r0 + (rows-1)/2) nearest rc
    c0 = int(np.floor(cc - (cols - 1) / 2.0 + 0.5))
    r0 = min(max(r0, 0), max(out.shape[0] - rows, 0))
    c0 = min(max(c0, 0), max(out.shape[1] - cols, 0))
    strip = out[r0 : r0 + rows, c0 : c0 + cols]
    strip += np.float32(fraction * total / strip.size)
    return out


def shift_image(image: np.ndarray, shift_px: float, direction_deg: float) -> np.ndarray:
    """``image`` moved by ``shift_px`` along ``direction_deg`` (0: +u, 90: -v), bilinear, zero fill."""
    if shift_px == 0:
        return np.asarray(image, dtype=np.float32).copy()
    t = np.radians(direction_deg)
    return scipy.ndimage.shift(
        np.asarray(image, dtype=np.float32),
        (-shift_px * np.sin(t), shift_px * np.cos(t)),
        order=1,
        mode="constant",
        cval=0.0,
    )


# ------------------------------------------------------------------------------------------ worker state
_STATE: dict = {}


def init_worker(config_data: dict, scene_dir: str, threads: int | None) -> None:
    """Process initialiser: the study config and scene directory; numba limited to ``threads``."""
    if threads is not None:
        import numba

        numba.set_num_threads(threads)
    _STATE.clear()
    _STATE.update(
        config=StudyConfig.model_validate(config_data), scene_dir=Path(scene_dir), truth={}, cams={}
    )


def _truth(phantom: str) -> np.ndarray:
    cache = _STATE["truth"]
    if phantom not in cache:
        cache[phantom] = np.load(truth_path(_STATE["scene_dir"], phantom))
    return cache[phantom]


def calibration_api():
    """The plate calibration and plate renderer (the calibration part of the package), or a clear :class:`StudyError`."""
    try:
        from reconstruction.calibration import DualPlanePlate, PlatePlacement, calibrate_view
        from sim.plate import render_plate
    except ImportError as exc:
        raise StudyError(
            "calibration_model: the pinhole-vs-polynomial study needs the polynomial camera and the plate "
            f"calibration (reconstruction.cameras.polynomial, reconstruction.calibration, sim.plate): {exc}. "
            "Set [calibration_model] enabled = false to run without it"
        ) from None
    return DualPlanePlate, PlatePlacement, calibrate_view, render_plate


def _fitted_camera(config: StudyConfig, rig: str, angle_deg: float):
    """A polynomial camera fitted from a rendered dual-plane plate image of the true pinhole camera."""
    key = (rig, round(float(angle_deg), 6))
    cache = _STATE["cams"]
    if key in cache:
        return cache[key]
    DualPlanePlate, PlatePlacement, calibrate_view, render_plate = calibration_api()
    p = config.calibration_model.plate
    plate = DualPlanePlate(
        front_shape=p.front_shape,
        back_shape=p.back_shape,
        pitch_mm=p.pitch_mm,
        plane_gap_mm=p.plane_gap_mm,
        dot_diameter_mm=p.dot_diameter_mm,
        origin_marker_diameter_mm=p.origin_marker_diameter_mm,
        name="phantom-study",
    )
    truth_camera = camera_at(rig_optics(config, rig), angle_deg)
    rng = np.random.default_rng(abs(int(angle_deg * 1e6)) % (2**32))
    image = render_plate(truth_camera, plate, PlatePlacement(), noise_std=p.noise_std, rng=rng)
    # the operator's clicks on the origin dot and its two neighbours (thesis 2.1.6), here from the true camera
    clicks = truth_camera.project(np.array([[0.0, 0.0, 0.0], [p.pitch_mm, 0.0, 0.0], [0.0, p.pitch_mm, 0.0]]))
    try:
        calibration = calibrate_view(
            image,
            plate,
            placements=PlatePlacement(),
            model="polynomial",
            order=p.order,
            view=f"theta {angle_deg:+.1f} deg",
            view_angle_deg=float(angle_deg),
            origin_px=tuple(clicks[0]),
            x_neighbour_px=tuple(clicks[1]),
            y_neighbour_px=tuple(clicks[2]),
        )
    except CtcError as exc:  # CalibrationError: too few dots, a rank-deficient fit
        raise StudyError(f"calibration_model: {exc}") from None
    # accuracy where it matters: against the true camera on a 9^3 lattice filling the volume
    d = config.domain
    axes = [np.linspace(lo, hi, 9) for lo, hi in (d.x_mm, d.y_mm, d.z_mm)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    volume_error = np.linalg.norm(calibration.camera.project(points) - truth_camera.project(points), axis=1)
    cache[key] = (
        calibration.camera,
        float(calibration.report.rms_px),
        float(np.sqrt(np.mean(volume_error**2))),
    )
    return cache[key]


def run_case(case: Case) -> CaseResult:
    """Evaluate one case in this process (the images come from the scene files; nothing is rendered)."""
    start = time.perf_counter()
    config: StudyConfig = _STATE["config"]
    scene_dir: Path = _STATE["scene_dir"]
    grid = study_grid(config)
    truth = _truth(case.phantom)
    cameras = arc_cameras(config, case.rig, case.beta_deg, case.views)
    images = [np.load(k.path(scene_dir)) for k in case.image_keys()]
    if case.reflection_view is not None:
        v = case.reflection_view - 1
        r = config.reflection
        images[v] = add_reflection(images[v], case.reflection_fraction, r.strip_rows, r.strip_cols)
    if case.shift_view is not None:
        v = case.shift_view - 1
        images[v] = shift_image(images[v], case.shift_px, case.shift_direction_deg)
    row = {
        "study": case.study,
        "phantom": case.phantom,
        "rig": case.rig,
        "beta_deg": case.beta_deg,
        "views": case.views,
        "method": case.method,
        "iterations": case.iterations,
        "relaxation": case.relaxation,
        "camera_model": case.camera_model,
        **dict(case.params),
    }
    if case.camera_model == "polynomial":
        fitted = [_fitted_camera(config, case.rig, a) for a in arc_angles_deg(case.beta_deg, case.views)]
        cameras = [cam for cam, _, _ in fitted]
        row["calibration_rms_px_mean"] = float(np.mean([f[1] for f in fitted]))  # fit residual on the dots
        row["calibration_rms_px_max"] = float(np.max([f[1] for f in fitted]))
        row["volume_rms_px_max"] = float(np.max([f[2] for f in fitted]))  # against the true camera
    order = None if case.view_order is None else [v - 1 for v in case.view_order]
    volume = reconstruct(
        images,
        cameras,
        grid,
        method=case.method,
        iterations=case.iterations,
        relaxation=case.relaxation,
        first_guess=config.reconstruction.first_guess,
        view_order=order,
        progress=False,
    )
    row["Q"] = quality(volume, truth)
    row["case_s"] = time.perf_counter() - start  # wall time of this case in its worker
    result = CaseResult(case, row)
    if case.keep_slice:
        j = int(np.argmin(np.abs(grid.axis_mm(1))))  # the XZ slice nearest Y = 0
        k = int(np.argmin(np.abs(grid.axis_mm(2))))  # the XY slice nearest Z = 0
        result.slices = {
            "xz_truth": truth[:, j, :].copy(),
            "xz_rec": volume[:, j, :].copy(),
            "xy_truth": truth[:, :, k].copy(),
            "xy_rec": volume[:, :, k].copy(),
        }
    return result


def render_task(key: ImageKey) -> ImageKey:
    """Render one scene image into ``scene_dir`` (worker side)."""
    from ctc.studies.phantom_study.scene import render_image

    image = render_image(_STATE["config"], key, _truth(key.phantom))
    np.save(key.path(_STATE["scene_dir"]), image)
    return key
