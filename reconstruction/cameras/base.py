"""The camera interface every model implements, and the rational form the projector kernels use.

A camera maps world points (mm, global frame of docs/conventions.md: Y up the burner axis) to pixel coordinates
``(u, v)``: u to the right (column), v down (row), pixel centres at integer coordinates, so pixel
``(row, col)`` covers ``u in [col - 0.5, col + 0.5)``. ``image_shape`` is ``(rows, cols)``.

For the matrix-free projector every model can also be written as a *rational polynomial*
(:class:`RationalMap`)::

    u = sum cu[a, b, c] x^a y^b z^c / sum cw[a, b, c] x^a y^b z^c
    v = sum cv[a, b, c] x^a y^b z^c / sum cw[a, b, c] x^a y^b z^c

with ``a, b, c`` in ``0..3``. A pinhole camera has degree-1 numerators and denominator; a Soloff
polynomial camera has ``cw = 1``. The kernels evaluate it along voxel rows without knowing the model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

MAX_DEGREE = 3


@dataclass(frozen=True)
class RationalMap:
    """Coefficients of ``u = cu / cw``, ``v = cv / cw`` over monomials ``x^a y^b z^c`` (arrays (4, 4, 4))."""

    cu: np.ndarray
    cv: np.ndarray
    cw: np.ndarray

    def __post_init__(self) -> None:
        for name in ("cu", "cv", "cw"):
            arr = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if arr.shape != (MAX_DEGREE + 1,) * 3:
                raise ValueError(f"RationalMap.{name} must have shape (4, 4, 4), got {arr.shape}")
            object.__setattr__(self, name, arr)

    def evaluate(self, points_mm: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) of world points (N, 3), by direct evaluation (reference)."""
        p = np.asarray(points_mm, dtype=np.float64)
        powers = [np.stack([p[:, k] ** e for e in range(MAX_DEGREE + 1)], axis=1) for k in range(3)]
        basis = np.einsum("na,nb,nc->nabc", *powers)
        w = np.einsum("nabc,abc->n", basis, self.cw)
        u = np.einsum("nabc,abc->n", basis, self.cu) / w
        v = np.einsum("nabc,abc->n", basis, self.cv) / w
        return np.stack([u, v], axis=1)


@runtime_checkable
class Camera(Protocol):
    """What the reconstruction needs from a camera model."""

    @property
    def image_shape(self) -> tuple[int, int]:
        """(rows, cols) of the images this camera records."""
        ...

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(N, 2)`` = (u, v) of world points ``(N, 3)`` in mm."""
        ...

    def as_rational(self) -> RationalMap:
        """The model as a rational polynomial, for the projector kernels."""
        ...

    def to_dict(self) -> dict:
        """Parameters as plain JSON-ready data (``{"model": ..., ...}``)."""
        ...
