"""The simulated camera's optics: refraction through the cylindrical quartz enclosure, and lens blur.

Geometry (docs/conventions.md): the enclosure is a fused-silica cylinder whose axis is parallel to Y through
``(0, y, annulus.axis_z_mm)`` = ``(0, y, -85 mm)``, outer diameter 210 mm, wall 3 mm. A ray from the
camera to a point inside is refracted twice (air -> glass at the outer surface, glass -> air at the
inner one) by Snell's law in vector form; a point inside the wall is refracted once; a point outside
the enclosure is seen directly.

:class:`RefractedCamera` wraps a pinhole camera: for each world point it finds, by Newton iteration,
the ray leaving the camera centre that reaches the point after refraction, and projects that ray's
direction with the pinhole. It has the camera interface that renderers use (``image_shape``,
``project``), so a renderer draws "through the glass" by using it in place of the pinhole.

The glass index is wavelength dependent (Malitson 1965 Sellmeier fit of fused silica: about 1.4856 at
310 nm, 1.4599 at 550 nm), so a visible-light calibration sees slightly different refraction than the
310 nm OH* imaging.

Blur: a thin lens of focal length f and f-number N focused at distance s_f images a point at s to
v(s) = 1 / (1/f - 1/s); its blur circle on the sensor has diameter ``c = (f/N) |v(s) - v(s_f)| / v(s)``.
Distances are along the optical axis in equivalent air path (glass counts as its length / n, the
paraxial focus shift of a plate), so the burner axis, where the lens is focused, stays sharp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from reconstruction.cameras.pinhole import PinholeCamera

_SELLMEIER_B = (0.6961663, 0.4079426, 0.8974794)
_SELLMEIER_C_UM = (0.0684043, 0.1162414, 9.896161)


def fused_silica_index(wavelength_nm: float | np.ndarray) -> float | np.ndarray:
    """Refractive index of fused silica (Malitson 1965, valid 0.21-3.7 um)."""
    lam2 = (np.asarray(wavelength_nm, dtype=np.float64) / 1000.0) ** 2
    n2 = 1.0 + sum(b * lam2 / (lam2 - c**2) for b, c in zip(_SELLMEIER_B, _SELLMEIER_C_UM, strict=True))
    result = np.sqrt(n2)
    return float(result) if result.ndim == 0 else result


@dataclass(frozen=True)
class Enclosure:
    """A glass cylinder with its axis parallel to Y through ``(axis_x_mm, *, axis_z_mm)``."""

    outer_radius_mm: float = 105.0
    wall_mm: float = 3.0
    axis_x_mm: float = 0.0
    axis_z_mm: float = -85.0
    material: str = "fused_silica"

    @property
    def inner_radius_mm(self) -> float:
        return self.outer_radius_mm - self.wall_mm

    @classmethod
    def from_rig(cls, rig) -> Enclosure | None:
        """The enclosure of a :class:`foundation.config.RigConfig` (``None`` when ``material = "none"``)."""
        if rig.enclosure.material == "none":
            return None
        return cls(
            outer_radius_mm=rig.enclosure.outer_diameter_mm / 2,
            wall_mm=rig.enclosure.wall_thickness_mm,
            axis_z_mm=rig.annulus.axis_z_mm,
            material=rig.enclosure.material,
        )

    def index(self, wavelength_nm: float) -> float:
        if self.material != "fused_silica":
            raise ValueError(f"no refractive index known for enclosure material {self.material!r}")
        return float(fused_silica_index(wavelength_nm))

    def radius_of(self, points_mm: np.ndarray) -> np.ndarray:
        """Distance of points (N, 3) from the cylinder axis."""
        p = np.asarray(points_mm, dtype=np.float64)
        return np.hypot(p[:, 0] - self.axis_x_mm, p[:, 2] - self.axis_z_mm)


def refract(d: np.ndarray, normal: np.ndarray, eta: float) -> np.ndarray:
    """Snell's law in vector form: unit directions (N, 3) through a surface with unit ``normal`` (N, 3)
    facing the incoming ray (``d . normal < 0``), ``eta = n_in / n_out``. Total internal reflection: NaN.
    """
    cos_i = -np.sum(d * normal, axis=1, keepdims=True)
    sin2_t = eta**2 * (1.0 - cos_i**2)
    with np.errstate(invalid="ignore"):
        t = eta * d + (eta * cos_i - np.sqrt(1.0 - sin2_t)) * normal
    t[(sin2_t > 1.0)[:, 0]] = np.nan
    return t


def _hit_cylinder(
    origin: np.ndarray, d: np.ndarray, radius: float, axis_xz: tuple[float, float]
) -> np.ndarray:
    """Ray parameter of the first crossing (t > 0) with a cylinder parallel to Y; NaN if none."""
    px, pz = origin[:, 0] - axis_xz[0], origin[:, 2] - axis_xz[1]
    qx, qz = d[:, 0], d[:, 2]
    a = qx * qx + qz * qz
    b = 2.0 * (px * qx + pz * qz)
    c = px * px + pz * pz - radius * radius
    disc = b * b - 4.0 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(disc)
        t1 = (-b - root) / (2.0 * a)
        t2 = (-b + root) / (2.0 * a)
    eps = 1e-9
    t = np.where(t1 > eps, t1, np.where(t2 > eps, t2, np.nan))
    return np.where(disc >= 0.0, t, np.nan)


def _outward_normal(points: np.ndarray, radius: float, axis_xz: tuple[float, float]) -> np.ndarray:
    n = np.zeros_like(points)
    n[:, 0] = (points[:, 0] - axis_xz[0]) / radius
    n[:, 2] = (points[:, 2] - axis_xz[1]) / radius
    return n


@dataclass
class TracedRays:
    """The last segment of traced rays and their optical path so far."""

    origin: np.ndarray
    """(N, 3) start of the last segment (the last surface crossed, or the camera centre)."""
    direction: np.ndarray
    """(N, 3) unit direction of the last segment."""
    air_path_mm: np.ndarray
    """(N,) equivalent air path up to ``origin`` (glass length / n)."""


def trace(
    centre_mm: np.ndarray, directions: np.ndarray, enclosure: Enclosure, n_glass: float, surfaces: np.ndarray
) -> TracedRays:
    """Trace rays from ``centre_mm`` through the first ``surfaces`` (0, 1 or 2 per ray) enclosure walls."""
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    n_rays = d.shape[0]
    origin = np.broadcast_to(np.asarray(centre_mm, dtype=np.float64), (n_rays, 3)).copy()
    path = np.zeros(n_rays)
    axis = (enclosure.axis_x_mm, enclosure.axis_z_mm)
    enter = surfaces >= 1
    if enter.any():
        t = _hit_cylinder(origin[enter], d[enter], enclosure.outer_radius_mm, axis)
        hit = origin[enter] + t[:, None] * d[enter]
        normal = _outward_normal(hit, enclosure.outer_radius_mm, axis)
        d[enter] = refract(d[enter], normal, 1.0 / n_glass)
        origin[enter] = hit
        path[enter] = t
    leave = surfaces >= 2
    if leave.any():
        t = _hit_cylinder(origin[leave], d[leave], enclosure.inner_radius_mm, axis)
        hit = origin[leave] + t[:, None] * d[leave]
        normal = _outward_normal(hit, enclosure.inner_radius_mm, axis)
        d[leave] = refract(d[leave], normal, n_glass)
        origin[leave] = hit
        path[leave] += t / n_glass
    return TracedRays(origin, d, path)


@dataclass(frozen=True)
class ThinLens:
    """A thin lens of ``focal_length_mm`` at ``f_number``, focused at ``focus_distance_mm``."""

    focal_length_mm: float = 100.0
    f_number: float = 2.8
    focus_distance_mm: float = 600.0

    def image_distance_mm(self, object_distance_mm: np.ndarray | float) -> np.ndarray:
        s = np.asarray(object_distance_mm, dtype=np.float64)
        return 1.0 / (1.0 / self.focal_length_mm - 1.0 / s)

    def blur_diameter_mm(self, object_distance_mm: np.ndarray | float) -> np.ndarray:
        """Blur-circle diameter on the sensor (mm) of a point at ``object_distance_mm`` (lens equation)."""
        aperture = self.focal_length_mm / self.f_number
        v = self.image_distance_mm(object_distance_mm)
        v_focus = self.image_distance_mm(self.focus_distance_mm)
        return aperture * np.abs(v - v_focus) / v


def hinge_pinhole(
    view_angle_deg: float,
    *,
    distance_mm: float = 600.0,
    height_mm: float = 25.0,
    lens: ThinLens | None = None,
    pixel_pitch_mm: float = 0.020,
    image_shape: tuple[int, int] = (400, 640),
) -> PinholeCamera:
    """The pinhole of a camera on the hinge at ``view_angle_deg``, aimed at the burner axis.

    Its focal length is the lens's image distance for the focus distance (so the pinhole has the
    magnification of the focused lens: 120 mm for a 100 mm lens focused at 600 mm).
    """
    lens = lens or ThinLens(focus_distance_mm=distance_mm)
    theta = np.radians(view_angle_deg)
    position = (distance_mm * np.sin(theta), height_mm, distance_mm * np.cos(theta))
    return PinholeCamera.look_at(
        position,
        (0.0, height_mm, 0.0),
        focal_length_mm=float(lens.image_distance_mm(lens.focus_distance_mm)),
        pixel_pitch_mm=pixel_pitch_mm,
        image_shape=image_shape,
    )


class RefractedCamera:
    """A pinhole camera looking through the enclosure: ``project`` includes the refraction.

    Parameters
    ----------
    base_pinhole:
        The camera without the glass (its centre and image mapping of ray directions).
    enclosure:
        The glass cylinder; ``None`` for no glass (then this is the pinhole itself).
    wavelength_nm:
        Sets the glass index (310 nm for OH*, ~550 nm for a visible-light calibration).
    lens:
        For :meth:`blur_diameter_px`; its ``focus_distance_mm`` is replaced by the equivalent air path
        to the point of the burner axis the camera aims at, unless ``focus_on_axis=False``.
    pixel_pitch_mm:
        Sensor pixel pitch (SA1.1: 20 um), for the blur in pixels.
    """

    def __init__(
        self,
        base_pinhole: PinholeCamera,
        enclosure: Enclosure | None,
        wavelength_nm: float = 310.0,
        *,
        lens: ThinLens | None = None,
        pixel_pitch_mm: float = 0.020,
        focus_on_axis: bool = True,
        tolerance_mm: float = 1e-9,
        max_iterations: int = 30,
    ) -> None:
        self.base = base_pinhole
        self.enclosure = enclosure
        self.wavelength_nm = float(wavelength_nm)
        self.n_glass = enclosure.index(wavelength_nm) if enclosure is not None else 1.0
        self.pixel_pitch_mm = pixel_pitch_mm
        self.centre_mm = base_pinhole.centre_mm
        forward = base_pinhole.matrix[2, :3]
        self.forward = forward / np.linalg.norm(forward)
        self._tol = tolerance_mm
        self._max_iter = max_iterations
        lens = lens or ThinLens()
        if focus_on_axis:
            aim = self._axis_point()
            focus = float(self.optical_distance_mm(aim[None, :])[0])
            lens = ThinLens(lens.focal_length_mm, lens.f_number, focus)
        self.lens = lens

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.base.image_shape

    def _axis_point(self) -> np.ndarray:
        """Where the optical axis crosses the burner axis (x = z = 0), or 600 mm ahead if it does not."""
        c, f = self.centre_mm, self.forward
        denom = f[0] ** 2 + f[2] ** 2
        t = -(c[0] * f[0] + c[2] * f[2]) / denom if denom > 1e-12 else 600.0
        return c + t * f

    def _surfaces(self, points: np.ndarray) -> np.ndarray:
        if self.enclosure is None:
            return np.zeros(len(points), dtype=np.int64)
        r = self.enclosure.radius_of(points)
        return np.where(
            r <= self.enclosure.inner_radius_mm, 2, np.where(r <= self.enclosure.outer_radius_mm, 1, 0)
        )

    def _miss(self, d: np.ndarray, points: np.ndarray, surfaces: np.ndarray, basis: tuple) -> np.ndarray:
        """Perpendicular miss of each traced ray from its point, in the (u, v) basis (N, 2)."""
        rays = trace(self.centre_mm, d, self.enclosure, self.n_glass, surfaces)
        w = points - rays.origin
        m = w - np.sum(w * rays.direction, axis=1, keepdims=True) * rays.direction
        return np.stack([np.sum(m * basis[0], axis=1), np.sum(m * basis[1], axis=1)], axis=1)

    def ray_directions(self, points_mm: np.ndarray) -> np.ndarray:
        """Unit directions (N, 3) of the rays leaving the camera centre that reach ``points_mm`` through
        the glass (Newton iteration on the two angles of the ray; NaN where no ray gets through)."""
        p = np.asarray(points_mm, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points_mm must be shaped (N, 3), got {p.shape}")
        d0 = p - self.centre_mm
        d0 /= np.linalg.norm(d0, axis=1, keepdims=True)
        surfaces = self._surfaces(p)
        refracted = surfaces > 0
        if not refracted.any():
            return d0
        q, d_start = p[refracted], d0[refracted]
        s = surfaces[refracted]
        # orthonormal basis (u, v) perpendicular to the straight line of sight
        helper = np.where(np.abs(d_start[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
        u = np.cross(d_start, helper)
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        v = np.cross(d_start, u)
        basis = (u, v)
        ab = np.zeros((len(q), 2))
        h = 1e-6
        for _ in range(self._max_iter):
            d = d_start + ab[:, :1] * u + ab[:, 1:] * v
            miss = self._miss(d, q, s, basis)
            if np.nanmax(np.abs(miss), initial=0.0) < self._tol:
                break
            jac = np.empty((len(q), 2, 2))
            for k, e in enumerate((u, v)):
                jac[:, :, k] = (self._miss(d + h * e, q, s, basis) - miss) / h
            with np.errstate(invalid="ignore"):
                step = np.linalg.solve(jac, -miss[:, :, None])[:, :, 0]
            ab += np.where(np.isfinite(step), step, np.nan)
        d = d_start + ab[:, :1] * u + ab[:, 1:] * v
        out = d0.copy()
        out[refracted] = d / np.linalg.norm(d, axis=1, keepdims=True)
        return out

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) of world points seen through the glass (NaN where no ray reaches)."""
        d = self.ray_directions(points_mm)
        return self.base.project(self.centre_mm + 100.0 * d)

    def optical_distance_mm(self, points_mm: np.ndarray) -> np.ndarray:
        """Equivalent air path (glass / n) from the camera centre to each point, along the optical axis."""
        p = np.asarray(points_mm, dtype=np.float64)
        d = self.ray_directions(p)
        if self.enclosure is None:
            path = np.linalg.norm(p - self.centre_mm, axis=1)
        else:
            rays = trace(self.centre_mm, d, self.enclosure, self.n_glass, self._surfaces(p))
            path = rays.air_path_mm + np.linalg.norm(p - rays.origin, axis=1)
        return path * (d @ self.forward)

    def blur_diameter_px(self, points_mm: np.ndarray) -> np.ndarray:
        """Blur-circle diameter (pixels) of each point, from the thin-lens equation."""
        return self.lens.blur_diameter_mm(self.optical_distance_mm(points_mm)) / self.pixel_pitch_mm

    def tabulated(
        self, lower_mm: tuple[float, float, float], upper_mm: tuple[float, float, float], step_mm: float = 1.0
    ) -> TabulatedCamera:
        """A fast stand-in: exact projections and blur on a grid over the box, interpolated trilinearly.

        The refracted mapping is smooth away from the glass: a 1 mm grid interpolates it to a few
        hundredths of a pixel at 70 degrees (tested; the blur to a few tenths, its V-shaped minimum at
        focus being a kink). Use it to render many voxels. Points outside the box, and within
        max(2 steps, 4 mm) of the glass (where the mapping bends sharply), are projected exactly.
        """
        return TabulatedCamera(self, lower_mm, upper_mm, step_mm)

    def as_rational(self):
        raise NotImplementedError(
            "RefractedCamera has no exact rational form: refraction through a cylinder is not a rational "
            "map. Render with project(), or fit a polynomial camera to projected points for the kernels."
        )

    def to_dict(self) -> dict:
        enc = self.enclosure
        return {
            "model": "refracted",
            "base": self.base.to_dict(),
            "wavelength_nm": self.wavelength_nm,
            "n_glass": self.n_glass,
            "enclosure": None
            if enc is None
            else {
                "outer_radius_mm": enc.outer_radius_mm,
                "wall_mm": enc.wall_mm,
                "axis_x_mm": enc.axis_x_mm,
                "axis_z_mm": enc.axis_z_mm,
                "material": enc.material,
            },
            "lens": {
                "focal_length_mm": self.lens.focal_length_mm,
                "f_number": self.lens.f_number,
                "focus_distance_mm": self.lens.focus_distance_mm,
            },
        }


class TabulatedCamera:
    """:class:`RefractedCamera` tabulated on a grid over a box (see :meth:`RefractedCamera.tabulated`)."""

    def __init__(
        self,
        exact: RefractedCamera,
        lower_mm: tuple[float, float, float],
        upper_mm: tuple[float, float, float],
        step_mm: float = 1.0,
    ) -> None:
        self.exact = exact
        lo, hi = np.asarray(lower_mm, dtype=np.float64), np.asarray(upper_mm, dtype=np.float64)
        if not np.all(hi > lo) or step_mm <= 0:
            raise ValueError(f"need lower < upper and step > 0, got {lower_mm}, {upper_mm}, {step_mm}")
        axes = [
            np.linspace(a, b, max(2, int(np.ceil((b - a) / step_mm)) + 1))
            for a, b in zip(lo, hi, strict=True)
        ]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        shape = tuple(len(a) for a in axes)
        uv = exact.project(grid).reshape(*shape, 2)
        blur = exact.blur_diameter_px(grid).reshape(shape)
        self._lo, self._hi = lo, hi
        enc = exact.enclosure
        # near the glass the mapping bends sharply (and has a kink at the surface): project exactly there
        self._safe_radius_mm = np.inf if enc is None else enc.inner_radius_mm - max(2.0 * step_mm, 4.0)
        self._uv = RegularGridInterpolator(axes, uv, method="linear")
        self._blur = RegularGridInterpolator(axes, blur, method="linear")

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.exact.image_shape

    def _inside(self, p: np.ndarray) -> np.ndarray:
        in_box = np.all((p >= self._lo) & (p <= self._hi), axis=1)
        if self.exact.enclosure is None:
            return in_box
        return in_box & (self.exact.enclosure.radius_of(p) < self._safe_radius_mm)

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        p = np.asarray(points_mm, dtype=np.float64)
        inside = self._inside(p)
        out = np.empty((len(p), 2))
        out[inside] = self._uv(p[inside])
        if not inside.all():
            out[~inside] = self.exact.project(p[~inside])
        return out

    def blur_diameter_px(self, points_mm: np.ndarray) -> np.ndarray:
        p = np.asarray(points_mm, dtype=np.float64)
        inside = self._inside(p)
        out = np.empty(len(p))
        out[inside] = self._blur(p[inside])
        if not inside.all():
            out[~inside] = self.exact.blur_diameter_px(p[~inside])
        return out

    def as_rational(self):
        return self.exact.as_rational()

    def to_dict(self) -> dict:
        return {
            **self.exact.to_dict(),
            "tabulated": {"lower_mm": self._lo.tolist(), "upper_mm": self._hi.tolist()},
        }
