"""What a case looks at: the phantom volumes, the camera arcs and the rendered images.

Two camera rigs: ``phantom`` (the thesis's phantom set-up, :class:`~.config.CamerasSection`) and
``experiment`` (the experiment's 600 mm, 7 px/mm layout, :class:`~.config.ExperimentStudy`). View k
(0-based) of an arc of ``n`` views over ``beta`` sits at ``theta_k = -beta/2 + k beta/(n-1)``, at
``(r sin theta, 0, r cos theta)`` looking at the origin (docs/conventions.md).

Axisymmetric shortcut: every camera of an arc is the theta = 0 camera turned about the Y axis, so a
phantom that is axisymmetric about Y looks the same from every view; for those phantoms one image is
rendered (at theta = 0) and serves every view angle. (The voxelised phantom is axisymmetric up to its
voxels; the renderer samples it trilinearly at twice the voxel density, and using the theta = 0 image
for every view changed Q by 2e-4 in a 13-view check.) Asymmetric phantoms are rendered per view.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ctc.studies.abel_phantom import abel_phantom, load_side_image, synthetic_side_image
from ctc.studies.phantom_study.config import StudyConfig
from reconstruction.cameras.pinhole import PinholeCamera
from reconstruction.grid import Grid
from reconstruction.phantoms import ConicalSheetPhantom
from reconstruction.phantoms_asymmetric import MultiLobeFlame, OneSidedFlame, TiltedFlame

AXISYMMETRIC = frozenset({"abel", "conical"})
RIGS = ("phantom", "experiment")


def study_grid(config: StudyConfig) -> Grid:
    d = config.domain
    return Grid(d.x_mm, d.y_mm, d.z_mm, d.voxels_per_mm)


def arc_angles_deg(beta_deg: float, views: int) -> np.ndarray:
    """View angles (degrees) of ``views`` views equally spaced over ``beta_deg`` centred on 0."""
    return np.linspace(-0.5 * beta_deg, 0.5 * beta_deg, views)


def angle_key(angle_deg: float) -> str:
    """A file-name-safe key of a view angle (to 1e-6 degree)."""
    return f"{angle_deg:+.6f}".replace(".", "p")


@dataclass(frozen=True)
class RigOptics:
    distance_mm: float
    focal_length_mm: float
    pixel_pitch_mm: float
    image_shape: tuple[int, int]
    principal_point_px: tuple[float, float]


def rig_optics(config: StudyConfig, rig: str) -> RigOptics:
    """The optics of the ``phantom`` or ``experiment`` rig."""
    if rig == "phantom":
        c = config.cameras
        return RigOptics(
            c.distance_mm,
            c.focal_length_mm,
            c.pixel_pitch_mm,
            tuple(c.image_shape),
            tuple(c.principal_point_px),
        )
    e = config.experiment
    rows, cols = e.image_shape
    focal = e.px_per_mm * e.distance_mm * e.pixel_pitch_mm  # magnification px_per_mm * pitch at the axis
    return RigOptics(e.distance_mm, focal, e.pixel_pitch_mm, (rows, cols), (cols / 2.0, rows / 2.0))


def camera_at(optics: RigOptics, angle_deg: float) -> PinholeCamera:
    t = np.radians(angle_deg)
    r = optics.distance_mm
    return PinholeCamera.look_at(
        (r * np.sin(t), 0.0, r * np.cos(t)),
        (0.0, 0.0, 0.0),
        focal_length_mm=optics.focal_length_mm,
        pixel_pitch_mm=optics.pixel_pitch_mm,
        image_shape=optics.image_shape,
        principal_point_px=optics.principal_point_px,
    )


def arc_cameras(config: StudyConfig, rig: str, beta_deg: float, views: int) -> list[PinholeCamera]:
    optics = rig_optics(config, rig)
    return [camera_at(optics, a) for a in arc_angles_deg(beta_deg, views)]


def _sheet(config: StudyConfig) -> ConicalSheetPhantom:
    c = config.phantoms.conical
    return ConicalSheetPhantom(
        base_radius_mm=c.base_radius_mm,
        half_angle_deg=c.half_angle_deg,
        thickness_mm=c.thickness_mm,
        length_mm=c.length_mm,
        base_mm=(0.0, c.base_y_mm, 0.0),
        axis_clear_mm=c.axis_clear_mm,
        threshold=c.threshold,
    )


def side_image(config: StudyConfig) -> tuple[np.ndarray, float]:
    """The Abel phantom's side image and its base row (the user's file, or our synthetic flame)."""
    a = config.phantoms.abel
    if a.image is not None:
        return load_side_image(a.image), a.base_row
    rows = int(round((a.synthetic_height_mm + 2.0) * a.px_per_mm))
    half_width_mm = a.synthetic_base_radius_mm + a.synthetic_height_mm * np.tan(
        np.radians(a.synthetic_half_angle_deg)
    )
    cols = 2 * int(np.ceil((half_width_mm + 3 * a.synthetic_sheet_mm) * a.px_per_mm)) + 1
    return synthetic_side_image(
        (rows, cols),
        a.px_per_mm,
        base_radius_mm=a.synthetic_base_radius_mm,
        half_angle_deg=a.synthetic_half_angle_deg,
        sheet_mm=a.synthetic_sheet_mm,
        height_mm=a.synthetic_height_mm,
    )


def phantom_volume(config: StudyConfig, name: str, grid: Grid | None = None) -> np.ndarray:
    """The named phantom sampled on the study's grid (float32 ``[ix, iy, iz]``)."""
    grid = grid or study_grid(config)
    p = config.phantoms
    if name == "abel":
        image, base_row = side_image(config)
        volume, _ = abel_phantom(
            grid,
            image,
            px_per_mm=p.abel.px_per_mm,
            base_row=base_row,
            base_y_mm=p.abel.base_y_mm,
            axis_col=p.abel.axis_col,
            threshold=p.abel.threshold,
            axis_zero_mm=p.abel.axis_zero_mm,
        )
        return volume
    sheet = _sheet(config)
    if name == "conical":
        return sheet.sample(grid)
    if name == "tilted":
        return TiltedFlame(sheet=sheet, **p.tilted.model_dump()).sample(grid)
    if name == "one_sided":
        return OneSidedFlame(sheet=sheet, **p.one_sided.model_dump()).sample(grid)
    if name == "multi_lobe":
        return MultiLobeFlame(sheet=sheet, **p.multi_lobe.model_dump()).sample(grid)
    raise ValueError(f"unknown phantom {name!r}")


@dataclass(frozen=True)
class ImageKey:
    """One rendered image: a phantom seen from ``angle_deg`` by the ``rig`` camera."""

    rig: str
    phantom: str
    angle_deg: float

    @classmethod
    def of(cls, rig: str, phantom: str, angle_deg: float) -> ImageKey:
        """The key of the image that serves this view (the theta = 0 image for axisymmetric phantoms)."""
        return cls(rig, phantom, 0.0 if phantom in AXISYMMETRIC else float(round(angle_deg, 6)))

    def path(self, scene_dir: Path) -> Path:
        return Path(scene_dir) / f"image_{self.rig}_{self.phantom}_{angle_key(self.angle_deg)}.npy"


def truth_path(scene_dir: Path, phantom: str) -> Path:
    return Path(scene_dir) / f"phantom_{phantom}.npy"


def render_image(config: StudyConfig, key: ImageKey, volume: np.ndarray) -> np.ndarray:
    """Render one image of ``volume`` (the renderer is deliberately not the reconstruction's projector)."""
    from sim.render import render

    c = config.cameras
    camera = camera_at(rig_optics(config, key.rig), key.angle_deg)
    seed = zlib.crc32(f"{key.rig}/{key.phantom}/{angle_key(key.angle_deg)}/{c.seed}".encode())
    return render(
        volume,
        study_grid(config),
        [camera],
        sigma_px=c.sigma_px,
        supersample=c.supersample,
        noise=c.noise,
        rng=np.random.default_rng(seed),
    )[0]
