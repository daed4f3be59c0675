"""The reference phantom: an axisymmetric hollow conical sheet, the flame brush of a bluff-body flame.

A premixed flame anchored on a conical bluff body burns in a thin sheet that leaves the bluff body's
rim and opens downstream as a cone; averaged over time it is a hollow cone of heat release with nothing
on the axis (the recirculation zone). The thesis built its phantom from an inverse Abel transform of
such a flame image, thresholded at 20 % of its maximum and zero near the axis (docs/conventions.md). Ours is
the same shape in closed form, so every test and later issue can rebuild it exactly:

- axial coordinate ``s`` (mm) along ``axis`` from ``base_mm`` (the sheet's root on the axis), radius
  ``r`` (mm) from the axis;
- sheet radius ``r_c(s) = base_radius_mm + s tan(half_angle_deg)``;
- across the sheet a Gaussian of FWHM ``thickness_mm`` in the distance normal to the cone,
  ``d = (r - r_c(s)) cos(half_angle)``;
- along the axis the envelope ``sin^2(pi s / length_mm)`` on ``0 <= s <= length_mm`` (zero outside):
  the brush brightens downstream of the anchoring point, peaks half way and burns out;
- zero within ``axis_clear_mm`` of the axis, then everything below ``threshold`` (0.2) of the sampled
  maximum set to zero.

The defaults fit the thesis's phantom domain (12 x 14 x 12 mm centred on the origin, Y -7..+7 mm): the
sheet starts 6 mm below the origin at a 1.5 mm radius and reaches about 5.2 mm at the top. Move or tilt
the axis (``base_mm``, ``axis``) for off-axis burners; :meth:`scaled` resizes it for larger volumes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid


@dataclass(frozen=True)
class ConicalSheetPhantom:
    """Hollow conical flame sheet (see module docstring for the formula)."""

    base_radius_mm: float = 1.5
    half_angle_deg: float = 17.0
    thickness_mm: float = 1.0
    length_mm: float = 12.0
    base_mm: tuple[float, float, float] = (0.0, -6.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    axis_clear_mm: float = 0.5
    threshold: float = 0.2

    def __post_init__(self) -> None:
        for name in ("base_radius_mm", "thickness_mm", "length_mm"):
            if not getattr(self, name) > 0:
                value = getattr(self, name)
                raise ReconstructionError(f"ConicalSheetPhantom.{name} = {value!r}: must be > 0")
        if not 0 <= self.half_angle_deg < 90:
            raise ReconstructionError(f"ConicalSheetPhantom.half_angle_deg = {self.half_angle_deg!r}: 0..90")
        if not 0 <= self.threshold < 1:
            raise ReconstructionError(f"ConicalSheetPhantom.threshold = {self.threshold!r}: must be in 0..1")
        if np.linalg.norm(self.axis) == 0:
            raise ReconstructionError("ConicalSheetPhantom.axis must be a non-zero vector")

    def evaluate(self, points_mm: np.ndarray) -> np.ndarray:
        """The sheet's intensity (0..1, before thresholding) at points (N, 3) mm."""
        p = np.asarray(points_mm, dtype=np.float64) - np.asarray(self.base_mm)
        axis = np.asarray(self.axis, dtype=np.float64) / np.linalg.norm(self.axis)
        s = p @ axis
        r = np.linalg.norm(p - s[:, None] * axis, axis=1)
        alpha = np.radians(self.half_angle_deg)
        d = (r - (self.base_radius_mm + s * np.tan(alpha))) * np.cos(alpha)
        sheet = np.exp(-4.0 * np.log(2.0) * (d / self.thickness_mm) ** 2)
        inside = (s >= 0) & (s <= self.length_mm)
        envelope = np.where(inside, np.sin(np.pi * np.clip(s, 0, self.length_mm) / self.length_mm) ** 2, 0.0)
        return np.where(r < self.axis_clear_mm, 0.0, sheet * envelope)

    def sample(self, grid: Grid) -> np.ndarray:
        """The phantom on ``grid`` (float32), thresholded at ``threshold`` of its sampled maximum."""
        x, y, z = grid.centres_mm()
        values = self.evaluate(np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)).reshape(grid.shape)
        peak = values.max()
        if peak <= 0:
            raise ReconstructionError(
                f"the phantom does not intersect the grid x={grid.x_mm}, y={grid.y_mm}, z={grid.z_mm} mm"
            )
        values[values < self.threshold * peak] = 0.0
        return values.astype(np.float32)

    def scaled(self, factor: float, base_mm: tuple[float, float, float] | None = None) -> ConicalSheetPhantom:
        """The same flame with every length times ``factor`` (root moved to ``base_mm`` if given)."""
        return replace(
            self,
            base_radius_mm=self.base_radius_mm * factor,
            thickness_mm=self.thickness_mm * factor,
            length_mm=self.length_mm * factor,
            axis_clear_mm=self.axis_clear_mm * factor,
            base_mm=tuple(np.asarray(self.base_mm) * factor) if base_mm is None else tuple(base_mm),
        )


def reference_phantom(grid: Grid) -> np.ndarray:
    """The reference phantom (default :class:`ConicalSheetPhantom`) sampled on ``grid``."""
    return ConicalSheetPhantom().sample(grid)
