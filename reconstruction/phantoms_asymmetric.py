"""Asymmetric phantoms: what an axisymmetric phantom study cannot test (thesis 3.2, further work 6.2.4).

Each is the reference conical flame sheet (:class:`~reconstruction.phantoms.ConicalSheetPhantom`)
disturbed in one way, with the same thresholding (20 % of the sampled maximum) and zero near its axis:

- :class:`TiltedFlame`: the whole flame leaned by ``tilt_deg`` towards the azimuth ``tilt_azimuth_deg``
  and its root moved off the grid centre by ``offset_x_mm`` / ``offset_z_mm`` (a burner that is not on
  the axis the cameras look at, or a flame pushed sideways by a swirling or cross flow).
- :class:`OneSidedFlame`: the heat release made stronger on one side,
  ``1 + amplitude cos(phi - azimuth_deg)`` around the axis, growing downstream as
  ``(s / length)^growth`` -- the shape of the forced flames of thesis 5.4, where the azimuthal mode
  makes one side of the flame brush release more heat than the other at a given phase.
- :class:`MultiLobeFlame`: the sheet radius modulated by ``lobes`` lobes,
  ``r_c(s, phi) = base_radius + s tan(half_angle) + lobe_amplitude_mm (s / length) cos(lobes (phi - phase))``,
  a wrinkled flame front (or a swirled flame's lobes) that no single view can resolve.

Azimuth ``phi`` is measured about the flame axis from +X towards +Z (``phi = atan2(z, x)`` for a
vertical axis). All lengths in mm; ``sample(grid)`` returns float32 volumes indexed ``[ix, iy, iz]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid
from reconstruction.phantoms import ConicalSheetPhantom


def sample_thresholded(evaluate, grid: Grid, threshold: float, name: str) -> np.ndarray:
    """``evaluate(points (N, 3) mm)`` on the voxel centres of ``grid``, thresholded at ``threshold * max``."""
    x, y, z = grid.centres_mm()
    values = evaluate(np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)).reshape(grid.shape)
    peak = float(values.max())
    if peak <= 0:
        raise ReconstructionError(
            f"the {name} phantom does not intersect the grid {grid.x_mm}, {grid.y_mm}, {grid.z_mm} mm"
        )
    values[values < threshold * peak] = 0.0
    return values.astype(np.float32)


def _axial_frame(sheet: ConicalSheetPhantom, points_mm: np.ndarray):
    """Axial distance ``s``, radius ``r`` and azimuth ``phi`` (rad) of points about the sheet's axis."""
    axis = np.asarray(sheet.axis, dtype=np.float64) / np.linalg.norm(sheet.axis)
    # a fixed transverse basis: e1 is +X projected normal to the axis (or +Z for an axis along X)
    ref = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    e1 = ref - (ref @ axis) * axis
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e1, axis)  # for a +Y axis: e1 = +X, e2 = +Z, so phi runs from +X towards +Z
    p = np.asarray(points_mm, dtype=np.float64) - np.asarray(sheet.base_mm)
    s = p @ axis
    a, b = p @ e1, p @ e2
    return s, np.hypot(a, b), np.arctan2(b, a)


@dataclass(frozen=True)
class TiltedFlame:
    """The reference flame leaned by ``tilt_deg`` towards ``tilt_azimuth_deg`` and moved off centre."""

    tilt_deg: float = 12.0
    tilt_azimuth_deg: float = 30.0
    offset_x_mm: float = 0.8
    offset_z_mm: float = -0.5
    sheet: ConicalSheetPhantom = field(default_factory=ConicalSheetPhantom)

    def __post_init__(self) -> None:
        if not 0 <= self.tilt_deg < 60:
            raise ReconstructionError(f"TiltedFlame.tilt_deg = {self.tilt_deg!r}: must be in [0, 60)")

    @property
    def axisymmetric(self) -> bool:
        return False

    def as_sheet(self) -> ConicalSheetPhantom:
        """The equivalent :class:`ConicalSheetPhantom` (tilted axis, moved root)."""
        t, a = np.radians(self.tilt_deg), np.radians(self.tilt_azimuth_deg)
        axis = (np.sin(t) * np.cos(a), np.cos(t), np.sin(t) * np.sin(a))
        base = np.asarray(self.sheet.base_mm) + np.array([self.offset_x_mm, 0.0, self.offset_z_mm])
        return ConicalSheetPhantom(
            base_radius_mm=self.sheet.base_radius_mm,
            half_angle_deg=self.sheet.half_angle_deg,
            thickness_mm=self.sheet.thickness_mm,
            length_mm=self.sheet.length_mm,
            base_mm=tuple(float(v) for v in base),
            axis=tuple(float(v) for v in axis),
            axis_clear_mm=self.sheet.axis_clear_mm,
            threshold=self.sheet.threshold,
        )

    def evaluate(self, points_mm: np.ndarray) -> np.ndarray:
        return self.as_sheet().evaluate(points_mm)

    def sample(self, grid: Grid) -> np.ndarray:
        return sample_thresholded(self.evaluate, grid, self.sheet.threshold, "tilted")


@dataclass(frozen=True)
class OneSidedFlame:
    """The reference flame with heat release ``1 + amplitude cos(phi - azimuth)`` growing downstream."""

    amplitude: float = 0.8
    azimuth_deg: float = 0.0
    growth: float = 1.0
    sheet: ConicalSheetPhantom = field(default_factory=ConicalSheetPhantom)

    def __post_init__(self) -> None:
        if not 0 <= self.amplitude <= 1:
            raise ReconstructionError(f"OneSidedFlame.amplitude = {self.amplitude!r}: must be in [0, 1]")
        if self.growth < 0:
            raise ReconstructionError(f"OneSidedFlame.growth = {self.growth!r}: must be >= 0")

    @property
    def axisymmetric(self) -> bool:
        return self.amplitude == 0

    def evaluate(self, points_mm: np.ndarray) -> np.ndarray:
        s, _, phi = _axial_frame(self.sheet, points_mm)
        along = np.clip(s / self.sheet.length_mm, 0.0, 1.0) ** self.growth
        side = 1.0 + self.amplitude * along * np.cos(phi - np.radians(self.azimuth_deg))
        return self.sheet.evaluate(points_mm) * side

    def sample(self, grid: Grid) -> np.ndarray:
        return sample_thresholded(self.evaluate, grid, self.sheet.threshold, "one-sided")


@dataclass(frozen=True)
class MultiLobeFlame:
    """The reference flame sheet with ``lobes`` lobes of radial amplitude growing to ``lobe_amplitude_mm``."""

    lobes: int = 3
    lobe_amplitude_mm: float = 1.2
    phase_deg: float = 0.0
    sheet: ConicalSheetPhantom = field(default_factory=ConicalSheetPhantom)

    def __post_init__(self) -> None:
        if not (isinstance(self.lobes, int) and self.lobes >= 1):
            raise ReconstructionError(f"MultiLobeFlame.lobes = {self.lobes!r}: must be an integer >= 1")
        if not 0 <= self.lobe_amplitude_mm < self.sheet.base_radius_mm + self.sheet.length_mm:
            raise ReconstructionError(
                f"MultiLobeFlame.lobe_amplitude_mm = {self.lobe_amplitude_mm!r}: must be >= 0"
            )

    @property
    def axisymmetric(self) -> bool:
        return self.lobe_amplitude_mm == 0

    def evaluate(self, points_mm: np.ndarray) -> np.ndarray:
        sh = self.sheet
        s, r, phi = _axial_frame(sh, points_mm)
        alpha = np.radians(sh.half_angle_deg)
        along = np.clip(s / sh.length_mm, 0.0, 1.0)
        lobe = self.lobe_amplitude_mm * along * np.cos(self.lobes * (phi - np.radians(self.phase_deg)))
        d = (r - (sh.base_radius_mm + s * np.tan(alpha) + lobe)) * np.cos(alpha)
        sheet = np.exp(-4.0 * np.log(2.0) * (d / sh.thickness_mm) ** 2)
        inside = (s >= 0) & (s <= sh.length_mm)
        envelope = np.where(inside, np.sin(np.pi * along) ** 2, 0.0)
        return np.where(r < sh.axis_clear_mm, 0.0, sheet * envelope)

    def sample(self, grid: Grid) -> np.ndarray:
        return sample_thresholded(self.evaluate, grid, self.sheet.threshold, "multi-lobe")
