"""What the simulated camera sees: the flame and the calibration plate through the quartz enclosure.

- :func:`view_camera`: the camera on the hinge at a view angle (``sim.optics.hinge_pinhole`` with the
  rig's hinge, lens and pixel pitch, cropped to the frame shape about the sensor centre) looking through
  the enclosure (``RefractedCamera``; 310 nm for OH*, 550 nm for the visible-light calibration),
  tabulated over a box for speed.
- :func:`render_basis`: images of the five basis fields of :class:`sim.flame.VFlame` through that
  camera: the line integrals of the continuous fields along the camera's own rays through the glass
  (:mod:`sim.line_integral`, ``supersample^2`` rays per pixel), blurred by the point spread function
  (``sigma_px``) and by the depth-dependent lens blur (the thin lens's blur circle of diameter c at each
  sample's optical distance, taken as a Gaussian of sigma c / 4), applied by sorting the samples into
  blur classes of ``blur_step_px`` and blurring each class's image. An optional reflection: the flame mirrored in a plane behind it (``reflection_plane_z_mm``,
  default the inner tube's surface behind the burner, 20 mm behind its axis) with a fraction
  ``reflection_fraction`` of its emission: the self-reflection the thesis saw as an artifact (5.4.3).
- :class:`FlameFrames`: the SimRig frame source ``frames(times_s, (rows, cols))``. Per view angle and
  frame shape it renders the basis images once; each frame is then the mean image plus the four basis
  images weighted by the flame's coefficients at the frame's time (exact for every phase and nodal-line
  orientation, one pass per frame), through the intensifier noise and the 12-bit ADC.
- :class:`CameraStand`: where the operator put the camera (the hinge angle; the real camera is moved by
  hand, so the simulator takes it over the simulator link), whether the calibration plate is in the
  burner, the lens cap is on, or the diffuser and the flat-field source are in front of the lens; :class:`PlateFrames` renders the plate at 550 nm with uneven lighting and depth-dependent
  defocus through the same optics when it is.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numba
import numpy as np
import scipy.ndimage

from foundation.config import RigConfig
from reconstruction.calibration.plate import PLATES, DualPlanePlate, PlatePlacement
from reconstruction.grid import Grid
from sim.annulus import AnnulusAcoustics
from sim.flame import N_BASIS, FlameAcoustics, VFlame
from sim.frame_sources import IntensifierNoise
from sim.line_integral import (
    auto_supersample,
    depth_classes,
    grid_centre_mm,
    line_integrals,
    lines_of_sight,
    pixel_area_mm2,
    subpixel_uv,
)
from sim.optics import Enclosure, RefractedCamera, TabulatedCamera, ThinLens, hinge_pinhole
from sim.plate import render_plate, uneven_illumination

FLAME_BOX_MM = ((-22.0, 22.0), (0.0, 46.0), (-22.0, 22.0))
"""Where the simulated flame is rendered from (covers the V-flame and the reconstruction volume)."""

FLAME_NOISE = IntensifierNoise()
"""Default noise of flame frames: intensifier shot noise, dark offset, read noise, 12-bit ADC."""
PLATE_NOISE = IntensifierNoise(counts_per_photoelectron=1.0, dark_counts=0.0)
"""Default noise of plate frames (visible light, no intensifier gain): shot and read noise, 12 bits."""

PLATE_WAVELENGTH_NM = 550.0
OH_WAVELENGTH_NM = 310.0


def view_camera(
    rig: RigConfig,
    view_angle_deg: float,
    image_shape: tuple[int, int] = (400, 640),
    *,
    wavelength_nm: float = OH_WAVELENGTH_NM,
    enclosure: bool = True,
    f_number: float | None = None,
) -> RefractedCamera:
    """The camera on the rig's hinge at ``view_angle_deg`` through the enclosure (exact refraction).

    ``enclosure=False`` removes the glass (the thesis's refraction test); ``f_number`` overrides the
    lens's (a stopped-down calibration).
    """
    hinge, lens_cfg = rig.camera.hinge, rig.camera.lens
    lens = ThinLens(lens_cfg.focal_length_mm, f_number or lens_cfg.f_number, hinge.distance_mm)
    pitch_mm = rig.camera.pixel_pitch_um * 1e-3
    base = hinge_pinhole(
        view_angle_deg,
        distance_mm=hinge.distance_mm,
        height_mm=hinge.height_mm,
        lens=lens,
        pixel_pitch_mm=pitch_mm,
        image_shape=(int(image_shape[0]), int(image_shape[1])),
    )
    glass = Enclosure.from_rig(rig) if enclosure else None
    return RefractedCamera(base, glass, wavelength_nm, lens=lens, pixel_pitch_mm=pitch_mm)


def flame_acoustics(rig: RigConfig, acoustics: AnnulusAcoustics) -> FlameAcoustics:
    """The acoustic field at the investigated flame: the first burner's azimuth."""
    return FlameAcoustics(acoustics, rig.burners.azimuths_deg[0])


def tabulated(camera: RefractedCamera, box_mm=FLAME_BOX_MM, step_mm: float = 2.0) -> TabulatedCamera:
    """``camera.tabulated`` over ``box_mm`` ((lo, hi) per axis)."""
    lower = tuple(b[0] for b in box_mm)
    upper = tuple(b[1] for b in box_mm)
    return camera.tabulated(lower, upper, step_mm)


IN_VIEW_MARGIN_PX = 100.0
"""How far outside the image (px, straight projection) :class:`InViewCamera` still refracts a point."""


def _near_image(uv: np.ndarray, shape: tuple[int, int], margin_px: float) -> np.ndarray:
    """True for image points ``uv`` (N, 2) at most ``margin_px`` outside an image of ``shape`` (rows, cols)."""
    rows, cols = shape
    u, v = uv[:, 0], uv[:, 1]
    return (u > -margin_px) & (u < cols + margin_px) & (v > -margin_px) & (v < rows + margin_px)


class InViewCamera:
    """A refracting camera that refracts only points near the image: points whose straight projection
    lands more than ``margin_px`` outside the image keep it (they are not seen either way; the glass
    moves points by at most a few tens of pixels), which saves the exact solve for plate dots far out
    of view next to the glass."""

    def __init__(self, camera, margin_px: float = IN_VIEW_MARGIN_PX) -> None:
        self.camera = camera
        self.base = camera.exact.base if isinstance(camera, TabulatedCamera) else camera.base
        self.margin_px = float(margin_px)

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.camera.image_shape

    def _near(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        uv = self.base.project(points)
        return uv, _near_image(uv, self.image_shape, self.margin_px)

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        p = np.asarray(points_mm, dtype=np.float64)
        uv, near = self._near(p)
        if near.any():
            uv[near] = self.camera.project(p[near])
        return uv

    def blur_diameter_px(self, points_mm: np.ndarray) -> np.ndarray:
        p = np.asarray(points_mm, dtype=np.float64)
        _, near = self._near(p)
        out = np.zeros(len(p))
        if near.any():
            out[near] = self.camera.blur_diameter_px(p[near])
        return out


def render_basis(
    basis: np.ndarray,
    grid: Grid,
    camera,
    *,
    sigma_px: float = 0.5,
    supersample: int | None = None,
    depth_blur: bool = True,
    blur_step_px: float = 0.5,
    reflection_fraction: float = 0.0,
    reflection_plane_z_mm: float = -20.0,
) -> np.ndarray:
    """Images ``(5, rows, cols)`` float32 of the basis fields (emission x mm^3 per pixel).

    Rays marched through the continuous basis fields (:func:`sim.line_integral.line_integrals`, the
    camera's own rays through the glass, ``supersample^2`` per pixel, by default
    :func:`sim.line_integral.auto_supersample`), scaled by the object-space area
    of a pixel at the grid centre. With ``depth_blur`` (a ``RefractedCamera`` or its tabulated form) each
    sample is sorted by the lens's blur at its optical distance into classes of ``blur_step_px`` of
    sigma, and each class's image is blurred by ``hypot(sigma_px, class sigma)``; otherwise all by
    ``sigma_px``. The reflection is the same rays mirrored in ``z = reflection_plane_z_mm`` (the mirror
    image of the field seen along them), with the blur of where the light really comes from.
    """
    fields = np.asarray(basis, np.float32)
    rows, cols = camera.image_shape
    centre = grid_centre_mm(grid)
    half_depth = 0.5 * float(np.linalg.norm(np.asarray(grid.shape) * grid.spacing_mm)) + 1.0
    supersample = supersample or auto_supersample(camera, grid)
    rays = lines_of_sight(camera, subpixel_uv((rows, cols), supersample), centre, half_depth)
    mirror, shift = np.array([1.0, 1.0, -1.0]), np.array([0.0, 0.0, 2 * reflection_plane_z_mm])
    corners = grid.corners_mm()
    if reflection_fraction > 0:
        corners = np.vstack([corners, corners * mirror + shift])
    classes = depth_classes(camera, corners, blur_step_px) if depth_blur else None
    layers = line_integrals(fields, grid, camera, supersample=supersample, rays=rays, classes=classes)
    if reflection_fraction > 0:
        mirrored = replace(rays, origin=rays.origin * mirror + shift, direction=rays.direction * mirror)
        seen = line_integrals(fields, grid, camera, supersample=supersample, rays=mirrored, classes=classes)
        layers = layers + reflection_fraction * seen
    images = np.zeros((N_BASIS, rows, cols), np.float64)
    for k in range(layers.shape[0]):
        if not layers[k].any():
            continue
        sigma = math.hypot(sigma_px, classes.sigma_px[k]) if classes is not None else sigma_px
        for b in range(N_BASIS):
            images[b] += scipy.ndimage.gaussian_filter(layers[k, b], sigma, mode="constant")
    return (images * pixel_area_mm2(camera, centre)).astype(np.float32)


@numba.njit(cache=True, parallel=True)
def _combine_counts(images, coeffs, limit, out):  # pragma: no cover - compiled
    """out[k] = clip(rint(images[0] + sum_j coeffs[k, j] images[j + 1]), 0, limit)."""
    rows, cols = images.shape[1], images.shape[2]
    for k in numba.prange(out.shape[0]):
        c0, c1, c2, c3 = coeffs[k, 0], coeffs[k, 1], coeffs[k, 2], coeffs[k, 3]
        for r in range(rows):
            for c in range(cols):
                value = np.rint(
                    images[0, r, c]
                    + c0 * images[1, r, c]
                    + c1 * images[2, r, c]
                    + c2 * images[3, r, c]
                    + c3 * images[4, r, c]
                )
                out[k, r, c] = 0 if value < 0 else (limit if value > limit else np.uint16(value))


def frames_from_basis(
    images: np.ndarray,
    coefficients: np.ndarray,
    noise: IntensifierNoise | None,
    rng: np.random.Generator,
    bit_depth: int = 12,
) -> np.ndarray:
    """uint16 frames ``(n, rows, cols)`` from basis images in counts and per-frame coefficients."""
    images = np.ascontiguousarray(images, dtype=np.float32)
    coefficients = np.ascontiguousarray(coefficients, dtype=np.float32).reshape(-1, N_BASIS - 1)
    out = np.empty((len(coefficients), *images.shape[1:]), np.uint16)
    if noise is None:
        _combine_counts(images, coefficients, 2**bit_depth - 1, out)
        return out
    for start in range(0, len(coefficients), 32):
        c = coefficients[start : start + 32]
        expected = images[0] + np.tensordot(c, images[1:], axes=1)
        out[start : start + 32] = noise.apply(expected, rng)
    return out


@dataclass
class PlateState:
    """The calibration plate: in the burner or not, and where (``PlatePlacement``)."""

    inserted: bool = False
    placement: PlatePlacement = field(default_factory=lambda: PlatePlacement((0.0, 25.0, 0.0)))
    plate: DualPlanePlate = field(default_factory=lambda: PLATES["design-dual-plane"])


@dataclass(frozen=True)
class TruthRecord:
    """The true flame of a batch of served frames: view angle, frame times (simulated s), coefficients."""

    view_angle_deg: float
    times_s: np.ndarray
    coefficients: np.ndarray
    """(n, 4) of :meth:`sim.flame.VFlame.coefficients` (zeros when unforced)."""
    freq_hz: float
    """forcing frequency (0 when unforced)."""


class CameraStand:
    """The operator's side of the simulated camera: the hinge angle and the calibration plate.

    The real camera is moved by hand along its hinge; in the simulator the angle is set over the link
    (``camera.set_view_angle``) and checked against ``camera.hinge``'s range.
    """

    def __init__(self, rig: RigConfig, view_angle_deg: float = 0.0) -> None:
        self.rig = rig
        self._lock = threading.Lock()
        self._angle = 0.0
        self.plate = PlateState()
        self.lens_capped = False
        """The lens cap is on (dark runs): no light reaches the sensor."""
        self.flat_field = False
        """The diffuser is in front of the lens and the flat-field source is lit (flat runs)."""
        self.set_view_angle(view_angle_deg)

    @property
    def view_angle_deg(self) -> float:
        with self._lock:
            return self._angle

    def set_view_angle(self, angle_deg: float) -> float:
        hinge = self.rig.camera.hinge
        angle = float(angle_deg)
        if not (math.isfinite(angle) and hinge.min_angle_deg <= angle <= hinge.max_angle_deg):
            raise ValueError(
                f"view angle {angle_deg!r} deg is off the hinge: allowed "
                f"{hinge.min_angle_deg:g}..{hinge.max_angle_deg:g} deg (camera.hinge)"
            )
        with self._lock:
            self._angle = angle
        return angle

    def set_plate(
        self,
        inserted: bool | None = None,
        origin_mm: tuple[float, float, float] | None = None,
        yaw_deg: float | None = None,
    ) -> PlateState:
        """Insert or remove the plate and/or move it; returns the new state."""
        with self._lock:
            state = self.plate
            placement = state.placement
            if origin_mm is not None or yaw_deg is not None:
                origin = tuple(
                    float(v) for v in (origin_mm if origin_mm is not None else placement.origin_mm)
                )
                if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
                    raise ValueError(f"plate origin_mm = {origin_mm!r}: three finite numbers (mm)")
                placement = PlatePlacement(
                    origin, float(yaw_deg if yaw_deg is not None else placement.yaw_deg)
                )
            self.plate = PlateState(
                state.inserted if inserted is None else bool(inserted), placement, state.plate
            )
            return self.plate


class PlateFrames:
    """Frames of the calibration plate through the enclosure at 550 nm (cached per view and shape).

    ``dot_counts`` / ``plate_counts``: levels of a dot and of the bare plate; ``lighting_gradient`` and
    ``vignetting``: uneven lighting (``sim.plate.uneven_illumination``); ``defocus``: each dot blurred by
    the lens's blur circle at its depth (``f_number`` overrides the lens's, e.g. a stopped-down
    calibration); ``enclosure=False`` takes the glass away (the thesis's refraction test); ``noise``:
    shot and read noise and the 12-bit ADC (``None``: the expected counts, rounded).
    """

    def __init__(
        self,
        rig: RigConfig,
        *,
        dot_counts: float = 2500.0,
        plate_counts: float = 300.0,
        lighting_gradient: float = 0.5,
        vignetting: float = 0.3,
        defocus: bool = True,
        f_number: float | None = None,
        supersample: int = 2,
        enclosure: bool = True,
        noise: IntensifierNoise | None = PLATE_NOISE,
        seed: int = 0,
    ) -> None:
        self.rig = rig
        self.enclosure = enclosure
        self.dot_counts, self.plate_counts = dot_counts, plate_counts
        self.lighting_gradient, self.vignetting = lighting_gradient, vignetting
        self.defocus, self.f_number, self.supersample = defocus, f_number, supersample
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        self._cache: dict[tuple, np.ndarray] = {}
        self._lock = threading.Lock()

    def image(self, view_angle_deg: float, shape: tuple[int, int], state: PlateState) -> np.ndarray:
        """Expected counts (rows, cols) of the plate seen from ``view_angle_deg``."""
        key = (float(view_angle_deg), tuple(shape), state.placement, state.plate.name)
        with self._lock:
            if key not in self._cache:
                self._cache = {key: self._render(view_angle_deg, shape, state)}  # keep the latest only
            return self._cache[key]

    def _render(self, view_angle_deg: float, shape: tuple[int, int], state: PlateState) -> np.ndarray:
        exact = view_camera(
            self.rig, view_angle_deg, shape, wavelength_nm=PLATE_WAVELENGTH_NM, f_number=self.f_number,
            enclosure=self.enclosure,
        )  # fmt: skip
        plate, placement = state.plate, state.placement
        dots = plate.dots(placement).world_mm
        # tabulate the refraction only around the dots InViewCamera refracts (near the image) and their
        # samples (within a dot's radius: far fewer pixels than the 50 px spare); e.g. 13 of 221 dots at
        # 256 x 256 px
        near = _near_image(exact.base.project(dots), shape, IN_VIEW_MARGIN_PX + 50.0)
        dots = dots[near] if near.any() else dots
        margin = plate.dot_diameter_mm + 1.0
        box = tuple((float(dots[:, k].min() - margin), float(dots[:, k].max() + margin)) for k in range(3))
        camera = InViewCamera(tabulated(exact, box, step_mm=2.0))
        blur = 0.0
        if self.defocus:

            def blur(points_mm: np.ndarray) -> np.ndarray:
                return np.nan_to_num(camera.blur_diameter_px(points_mm), nan=0.0) / 4.0

        illumination = uneven_illumination(shape, gradient=self.lighting_gradient, vignetting=self.vignetting)
        return render_plate(
            camera, plate, placement, dot_level=self.dot_counts, plate_level=self.plate_counts,
            supersample=self.supersample, blur_sigma_px=blur, illumination=illumination,
        )  # fmt: skip

    def __call__(self, times_s: np.ndarray, shape: tuple[int, int], view_angle_deg: float,
                 state: PlateState) -> np.ndarray:  # fmt: skip
        expected = self.image(view_angle_deg, shape, state)
        n = len(np.atleast_1d(times_s))
        if self.noise is None:
            return np.repeat(np.clip(np.rint(expected), 0, 4095).astype(np.uint16)[None], n, axis=0)
        with self._lock:
            return np.stack([self.noise.apply(expected, self._rng) for _ in range(n)]).reshape(n, *shape)


class FlameFrames:
    """The SimRig frame source: the simulated flame through the enclosure at the stand's view angle.

    ``frames(times_s, (rows, cols)) -> uint16 (n, rows, cols)``. Dark frames while the flame is out; when
    lit, the flame at each time: its coefficients from the acoustic field at the flame
    (:class:`sim.flame.FlameAcoustics`; zero below ``forced_threshold_pa``, the mean flame). The basis
    images are rendered per (view angle, shape, forcing frequency) on a grid of ``voxels_per_mm`` over
    :data:`FLAME_BOX_MM` and kept (the latest few).
    """

    def __init__(
        self,
        rig: RigConfig,
        acoustics: FlameAcoustics,
        flame_lit: Callable[[], bool],
        view_angle_deg: Callable[[], float],
        *,
        lit_at: Callable[[np.ndarray], np.ndarray] | None = None,
        flame: VFlame | None = None,
        voxels_per_mm: float = 2.0,
        counts_per_emission: float = 18000.0,
        forced_threshold_pa: float = 20.0,
        reflection_fraction: float = 0.0,
        noise: IntensifierNoise | None = FLAME_NOISE,
        seed: int = 0,
    ) -> None:
        self.rig = rig
        self.acoustics = acoustics
        self.flame_lit = flame_lit
        self.lit_at = lit_at
        """Optional ``lit_at(times_s) -> bool array``: whether the flame burned at past times, so a frame
        exposed before the flame went out shows it (and one after does not), whenever it is read out."""
        self.view_angle_deg = view_angle_deg
        self.flame = flame or VFlame()
        self.grid = Grid(*FLAME_BOX_MM, voxels_per_mm=voxels_per_mm)
        self.counts_per_emission = float(counts_per_emission)
        """Counts per unit of emission x mm^3 reaching a pixel (sets the brightness)."""
        self.forced_threshold_pa = float(forced_threshold_pa)
        self.reflection_fraction = float(reflection_fraction)
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._images: dict[tuple, np.ndarray] = {}
        self.cached_views = 4
        """How many (view, frame shape, frequency) sets of basis images are kept rendered."""
        self.truth_log: list[TruthRecord] = []
        """Every lit frame served, in order: the simulator's truth, for scoring reconstructions."""

    def coefficients(self, times_s: np.ndarray) -> tuple[np.ndarray, float]:
        """The flame's coefficients ``(n, 4)`` at ``times_s`` and the forcing frequency (0: unforced)."""
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        p, u, freq = self.acoustics.at(t)
        if freq == 0.0 or (np.abs(p).max(initial=0.0) < self.forced_threshold_pa
                           and np.abs(u).max(initial=0.0) < self.forced_threshold_pa):  # fmt: skip
            return np.zeros((t.size, N_BASIS - 1)), 0.0
        return self.flame.coefficients(p, u, 2 * np.pi * freq * t), freq

    def basis_images(self, view_angle_deg: float, shape: tuple[int, int], freq_hz: float) -> np.ndarray:
        """Basis images in counts ``(5, rows, cols)`` for one view, shape and forcing frequency."""
        key = (round(float(view_angle_deg), 6), tuple(int(s) for s in shape), round(float(freq_hz), 1))
        with self._lock:
            if key not in self._images:
                camera = tabulated(view_camera(self.rig, view_angle_deg, shape))
                basis = self.flame.basis(self.grid, freq_hz)
                images = render_basis(basis, self.grid, camera, reflection_fraction=self.reflection_fraction)
                if len(self._images) >= self.cached_views:
                    self._images.pop(next(iter(self._images)))
                self._images[key] = images * self.counts_per_emission
            return self._images[key]

    def expected(self, times_s: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """Noiseless expected counts (n, rows, cols) float32 of the lit flame at ``times_s``."""
        coeffs, freq = self.coefficients(times_s)
        images = self.basis_images(self.view_angle_deg(), shape, freq)
        return images[0] + np.tensordot(coeffs.astype(np.float32), images[1:], axes=1)

    def capture(self, times_s: np.ndarray, shape: tuple[int, int]) -> Callable[[int, int], np.ndarray]:
        """Expose frames at ``times_s`` now; returns ``render(first, count)`` for the readout.

        The flame's state (lit or not, the coefficients, the view angle) is taken when the frames are
        exposed, as on a real camera: a flame put out while the frames download does not darken them.
        """
        shape = (int(shape[0]), int(shape[1]))
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        lit = self.flame_lit()
        coeffs, freq = self.coefficients(t) if lit else (np.zeros((t.size, N_BASIS - 1)), 0.0)
        angle = self.view_angle_deg()
        if lit:
            with self._lock:
                self.truth_log.append(TruthRecord(angle, t.copy(), coeffs, freq))

        def render(first: int, count: int) -> np.ndarray:
            dark = np.zeros((N_BASIS, *shape), np.float32)
            images = self.basis_images(angle, shape, freq) if lit else dark
            part = coeffs[first : first + count]
            burned = self.lit_at(t[first : first + count]) if lit and self.lit_at is not None else None
            with self._lock:
                frames = frames_from_basis(images, part, self.noise, self._rng)
                if burned is not None and not burned.all():
                    frames[~burned] = frames_from_basis(dark, part[~burned], self.noise, self._rng)
            return frames

        return render

    def __call__(self, times_s: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """Frames exposed at ``times_s`` and read out at once."""
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        return self.capture(t, shape)(0, t.size)
