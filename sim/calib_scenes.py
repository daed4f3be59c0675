"""Simulated calibration sets for the calibration diagnostics, with their truth.

- :func:`rig_camera`: the hinge camera at a view angle, through the quartz enclosure or not
  (:class:`sim.optics.RefractedCamera`), optionally at a coarser pixel pitch for fast tests.
- :class:`PlateFrameTable`: a fast stand-in for an exact (Newton-solved) refracted projection *near one
  plate placement*: exact projections on a grid in the plate's own frame, interpolated by cubic splines
  (``scipy.ndimage.map_coordinates``, order 3). Rendering a plate projects hundreds of thousands of disc
  samples; the table makes that a fraction of a second. The truth of every accuracy figure is still the
  exact camera.
- :func:`render_view`: one calibration image with depth-dependent defocus from the camera's thin lens
  (the blur circle of diameter ``c`` as a Gaussian of the same second moment, ``sigma = c / 4``).
- :func:`repositioning_set`: N images of the plate placed N times with a known rigid jitter.

Knows nothing of the dot detector.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_dilation, distance_transform_edt, map_coordinates, spline_filter

from reconstruction.calibration.plate import DualPlanePlate, PlatePlacement
from sim.optics import Enclosure, RefractedCamera, ThinLens, hinge_pinhole
from sim.plate import render_plate, uneven_illumination

CALIBRATION_WAVELENGTH_NM = 550.0  # visible light of the plate's lamp
OFF_IMAGE_PX = -1.0e6
SPLINE_MARGIN_STEPS = 4
SPLINE_PAD = 12  # as scipy.ndimage pads before its spline prefilter in mode 'nearest'
BLUR_DIAMETER_TO_SIGMA = 0.25  # a uniform blur disc of diameter c has a per-axis std of c / 4


def rig_camera(
    view_angle_deg: float,
    *,
    enclosure: bool = True,
    wavelength_nm: float = CALIBRATION_WAVELENGTH_NM,
    pixel_pitch_mm: float = 0.020,
    image_shape: tuple[int, int] = (400, 640),
    f_number: float = 2.8,
) -> RefractedCamera:
    """The campaign camera on the hinge at ``view_angle_deg`` (600 mm, 100 mm lens focused on the axis).

    ``pixel_pitch_mm`` / ``image_shape`` scale the sensor (0.040 mm and (200, 320) keep the field of view
    with a quarter of the pixels, for fast tests).
    """
    base = hinge_pinhole(view_angle_deg, pixel_pitch_mm=pixel_pitch_mm, image_shape=image_shape)
    return RefractedCamera(
        base,
        Enclosure() if enclosure else None,
        wavelength_nm,
        lens=ThinLens(f_number=f_number),
        pixel_pitch_mm=pixel_pitch_mm,
    )


class PlateFrameTable:
    """``camera.project`` tabulated on a grid in the frame of one plate placement (cubic splines).

    The grid spans the plate's lattice extent plus ``margin_mm`` in x and y and ``depth_mm`` either side
    of its planes; points outside are projected exactly.
    """

    def __init__(
        self,
        camera,
        plate: DualPlanePlate,
        placement: PlatePlacement,
        *,
        step_mm: float = 2.5,
        margin_mm: float = 8.0,
        depth_mm: float = 3.0,
    ) -> None:
        self.camera = camera
        self.placement = placement
        local = plate.dots(placement).local_mm
        if len(local) == 0:
            raise ValueError(f"no dot of the plate at {placement} lies inside the enclosure")
        # at least SPLINE_MARGIN_STEPS nodes beyond the dots on every side: the spline's edge conditions
        # distort the first nodes (with 5 nodes in depth the dots were 0.14 px off at 30 degrees)
        pad = np.maximum([margin_mm, margin_mm, depth_mm], SPLINE_MARGIN_STEPS * step_mm)
        lo, hi = local.min(axis=0) - pad, local.max(axis=0) + pad
        n = np.maximum(np.ceil((hi - lo) / step_mm).astype(int) + 1, 4)
        self._lo, self._step = lo, (hi - lo) / (n - 1)
        axes = [lo[k] + self._step[k] * np.arange(n[k]) for k in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        uv = camera.project(placement.to_global(grid)).reshape(*n, 2)
        # where no ray gets through, fill the grid from the nearest good node (the cubic prefilter would
        # spread NaN along whole grid lines) and project exactly near those nodes
        bad = ~np.all(np.isfinite(uv), axis=-1)
        if bad.any():
            nearest = distance_transform_edt(bad, return_distances=False, return_indices=True)
            uv = uv[tuple(nearest)]
        self._bad = binary_dilation(bad, iterations=2).astype(np.float64)
        self._n = n
        # spline coefficients computed once, padded as map_coordinates(mode="nearest") pads internally
        self._uv = [
            spline_filter(np.pad(uv[..., k], SPLINE_PAD, mode="edge"), order=3, mode="nearest")
            for k in range(2)
        ]

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.camera.image_shape

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        p = np.asarray(points_mm, dtype=np.float64)
        local = (p - np.asarray(self.placement.origin_mm)) @ self.placement.rotation
        idx = (local - self._lo) / self._step
        in_box = np.all((idx >= 1) & (idx <= self._n - 2), axis=1)
        out = np.full((len(p), 2), OFF_IMAGE_PX)
        for k in range(2):
            out[in_box, k] = map_coordinates(
                self._uv[k], idx[in_box].T + SPLINE_PAD, order=3, mode="nearest", prefilter=False
            )
        near_bad = np.zeros(len(p), dtype=bool)
        near_bad[in_box] = map_coordinates(self._bad, idx[in_box].T, order=1) > 0
        exact = ~in_box | near_bad
        if exact.any():
            uv = self.camera.project(p[exact])
            # where no ray gets through (grazing incidence) keep the table's smooth continuation inside
            # the box (the renderer needs finite, smooth projections), or put the point far off the image
            keep = np.all(np.isfinite(uv), axis=1)
            rows = np.flatnonzero(exact)
            out[rows[keep]] = uv[keep]
        return out


class ClippedPlate:
    """A plate whose dots outside the enclosure's inner surface are missing (the plate is cut to fit).

    A 100 mm plate turned about the vertical, or moved towards the camera in a traverse, would reach
    through the glass; on the rig it cannot. The renderer sees only the dots inside ``inner radius -
    dot radius`` (everything else delegates to ``plate``, which still identifies the dots).
    """

    def __init__(self, plate: DualPlanePlate, enclosure: Enclosure | None) -> None:
        self.plate = plate
        self.enclosure = enclosure

    def __getattr__(self, name: str):
        return getattr(self.plate, name)

    def dots(self, placement: PlatePlacement | None = None):
        dots = self.plate.dots(placement)
        if self.enclosure is None:
            return dots
        inside = (
            self.enclosure.radius_of(dots.world_mm) < self.enclosure.inner_radius_mm - dots.diameter_mm / 2
        )
        return dots.select(inside)


def dot_blur_sigma_px(camera, plate: DualPlanePlate, placement: PlatePlacement) -> np.ndarray:
    """Gaussian defocus sigma (px) of every dot of ``plate`` from the camera's thin lens."""
    blur = BLUR_DIAMETER_TO_SIGMA * camera.blur_diameter_px(plate.dots(placement).world_mm)
    return np.nan_to_num(blur, nan=0.0)


def render_view(
    camera,
    plate: DualPlanePlate,
    placement: PlatePlacement,
    *,
    noise_std: float = 2.0,
    illumination: float = 0.3,
    defocus: bool = True,
    supersample: int = 2,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """A calibration image of ``plate`` at ``placement`` through ``camera`` (a :class:`RefractedCamera`).

    ``illumination``: the gradient (and half of it as vignetting) of an uneven lighting field; 0 for even
    light. ``defocus``: blur each dot by the thin-lens blur at its position.
    """
    plate = ClippedPlate(plate, getattr(camera, "enclosure", None))
    table = PlateFrameTable(camera, plate, placement)
    blur = dot_blur_sigma_px(camera, plate, placement) if defocus else 0.0
    light = (
        uneven_illumination(camera.image_shape, gradient=illumination, vignetting=illumination / 2)
        if illumination > 0
        else None
    )
    return render_plate(
        table,
        plate,
        placement,
        supersample=supersample,
        blur_sigma_px=blur,
        illumination=light,
        noise_std=noise_std,
        rng=rng if rng is not None else np.random.default_rng(0),
    )


@dataclass(frozen=True)
class RepositioningSet:
    """N calibration images of one plate placed N times, with the placements actually used."""

    images: list[np.ndarray]
    placements: list[PlatePlacement]
    nominal: PlatePlacement
    sigma_mm: float
    noise_std: float

    def offsets_mm(self) -> np.ndarray:
        """(N, 3) offsets of each placement from the nominal one, global mm."""
        return np.array([p.origin_mm for p in self.placements]) - np.asarray(self.nominal.origin_mm)


def repositioning_set(
    camera,
    plate: DualPlanePlate,
    n_images: int,
    *,
    nominal: PlatePlacement | None = None,
    sigma_mm: float = 0.05,
    sigma_depth_mm: float | None = None,
    sigma_yaw_deg: float = 0.0,
    noise_std: float = 3.0,
    illumination: float = 0.3,
    defocus: bool = True,
    supersample: int = 2,
    seed: int = 0,
) -> RepositioningSet:
    """Render the plate ``n_images`` times, each placement jittered rigidly about ``nominal``.

    The origin moves by a normal offset of ``sigma_mm`` in X and Y and ``sigma_depth_mm`` (default
    ``sigma_mm``) in Z, and turns by ``sigma_yaw_deg``; each image has its own pixel noise.
    """
    rng = np.random.default_rng(seed)
    nominal = nominal or PlatePlacement()
    depth = sigma_mm if sigma_depth_mm is None else sigma_depth_mm
    plate = ClippedPlate(plate, getattr(camera, "enclosure", None))
    table = PlateFrameTable(camera, plate, nominal, depth_mm=3.0 + 5 * depth)
    base_blur = dot_blur_sigma_px(camera, plate, nominal) if defocus else 0.0
    light = (
        uneven_illumination(camera.image_shape, gradient=illumination, vignetting=illumination / 2)
        if illumination > 0
        else None
    )
    images, placements = [], []
    for _ in range(n_images):
        offset = rng.normal(0.0, [sigma_mm, sigma_mm, depth])
        placement = PlatePlacement(
            tuple(float(v) for v in np.asarray(nominal.origin_mm) + offset),
            nominal.yaw_deg + float(rng.normal(0.0, sigma_yaw_deg)) if sigma_yaw_deg > 0 else nominal.yaw_deg,
        )
        images.append(
            render_plate(
                table,  # it covers the jittered placements too
                plate,
                placement,
                supersample=supersample,
                blur_sigma_px=base_blur,
                illumination=light,
                noise_std=noise_std,
                rng=rng,
            )
        )
        placements.append(placement)
    return RepositioningSet(images, placements, nominal, sigma_mm, noise_std)


def traverse_placements(
    base: PlatePlacement, offsets_mm: Sequence[float], along_normal: bool = True
) -> list[PlatePlacement]:
    """The plate moved by each of ``offsets_mm`` along its normal (a depth traverse)."""
    n = base.normal if along_normal else np.array([0.0, 0.0, 1.0])
    return [base.shifted(tuple(float(v) for v in d * n)) for d in offsets_mm]
