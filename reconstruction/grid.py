"""The voxel grid: a box in the global frame (mm) cut into cubic voxels.

Voxel ``(ix, iy, iz)`` is centred at ``x = x_lo + (ix + 0.5) / voxels_per_mm`` (and likewise in y and z),
so the voxels tile ``[lo, hi)`` exactly when the extent is a whole number of voxels; otherwise the
number of voxels is rounded to the nearest integer and the grid is centred on the requested box.
Volumes are float32 arrays indexed ``[ix, iy, iz]`` (Y up the burner axis, docs/conventions.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from reconstruction.errors import ReconstructionError


@dataclass(frozen=True)
class Grid:
    """A box ``x_mm x y_mm x z_mm`` (each ``(lo, hi)``) at ``voxels_per_mm`` voxels per mm."""

    x_mm: tuple[float, float]
    y_mm: tuple[float, float]
    z_mm: tuple[float, float]
    voxels_per_mm: float = 8.0
    shape: tuple[int, int, int] = field(init=False)
    origin_mm: tuple[float, float, float] = field(init=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.voxels_per_mm) and self.voxels_per_mm > 0):
            raise ReconstructionError(f"Grid.voxels_per_mm = {self.voxels_per_mm!r}: must be > 0")
        shape = []
        origin = []
        for name in ("x_mm", "y_mm", "z_mm"):
            bounds = getattr(self, name)
            lo, hi = _bounds(name, bounds)
            object.__setattr__(self, name, (lo, hi))
            n = int(round((hi - lo) * self.voxels_per_mm))
            if n < 1:
                raise ReconstructionError(
                    f"Grid.{name} = {bounds!r} holds no voxel at {self.voxels_per_mm} voxels/mm: "
                    f"the extent must be at least {1 / self.voxels_per_mm:g} mm"
                )
            shape.append(n)
            origin.append(0.5 * (lo + hi) - 0.5 * n * self.spacing_mm)
        object.__setattr__(self, "shape", tuple(shape))
        object.__setattr__(self, "origin_mm", tuple(origin))

    @property
    def spacing_mm(self) -> float:
        """Edge length of one voxel, mm."""
        return 1.0 / self.voxels_per_mm

    @property
    def size(self) -> int:
        """Number of voxels."""
        return int(np.prod(self.shape))

    def axis_mm(self, axis: int) -> np.ndarray:
        """Voxel-centre coordinates along ``axis`` (0 = x, 1 = y, 2 = z), mm."""
        n = self.shape[axis]
        return self.origin_mm[axis] + (np.arange(n) + 0.5) * self.spacing_mm

    def centres_mm(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Voxel-centre coordinate arrays ``(x, y, z)``, each of the grid's shape (``indexing="ij"``)."""
        return tuple(np.meshgrid(self.axis_mm(0), self.axis_mm(1), self.axis_mm(2), indexing="ij"))

    def corners_mm(self) -> np.ndarray:
        """The 8 corners of the box covered by the voxels, (8, 3) mm."""
        lo = np.asarray(self.origin_mm)
        hi = lo + np.asarray(self.shape) * self.spacing_mm
        return np.array(
            [[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
        )

    def zeros(self) -> np.ndarray:
        """A float32 volume of zeros, indexed ``[ix, iy, iz]``."""
        return np.zeros(self.shape, dtype=np.float32)

    def check_volume(self, volume: np.ndarray, name: str = "volume") -> np.ndarray:
        """``volume`` as a float32 array of this grid's shape, or a :class:`ReconstructionError`."""
        arr = np.asarray(volume)
        if arr.shape != self.shape:
            raise ReconstructionError(f"{name} has shape {arr.shape}; the grid needs {self.shape}")
        return np.ascontiguousarray(arr, dtype=np.float32)


def _bounds(name: str, bounds: Sequence[float]) -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ReconstructionError(f"Grid.{name} = {bounds!r}: must be a pair (lo, hi) in mm") from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        raise ReconstructionError(f"Grid.{name} = {bounds!r}: needs finite lo < hi (mm)")
    return lo, hi
