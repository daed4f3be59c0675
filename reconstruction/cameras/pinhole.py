"""The pinhole camera: a 3x4 projection matrix ``P`` with ``[u w, v w, w] = P [x, y, z, 1]``."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from reconstruction.cameras.base import MAX_DEGREE, RationalMap


class PinholeCamera:
    """An ideal pinhole camera.

    Build it from a projection matrix (:meth:`from_matrix`) or from physical parameters
    (:meth:`look_at`). Pixel convention: see :mod:`reconstruction.cameras.base`.
    """

    def __init__(self, matrix: np.ndarray, image_shape: Sequence[int]) -> None:
        matrix = np.asarray(matrix, dtype=np.float64)
        if matrix.shape != (3, 4) or not np.all(np.isfinite(matrix)):
            raise ValueError(f"a projection matrix must be a finite 3x4 array, got shape {matrix.shape}")
        rows, cols = (int(n) for n in image_shape)
        if rows <= 0 or cols <= 0:
            raise ValueError(f"image_shape must be positive (rows, cols), got {tuple(image_shape)}")
        self.matrix = matrix
        self._image_shape = (rows, cols)

    @classmethod
    def from_matrix(cls, matrix: np.ndarray, image_shape: Sequence[int]) -> PinholeCamera:
        """A camera from its 3x4 projection matrix and ``(rows, cols)``."""
        return cls(matrix, image_shape)

    @classmethod
    def look_at(
        cls,
        position_mm: Sequence[float],
        target_mm: Sequence[float],
        *,
        focal_length_mm: float,
        pixel_pitch_mm: float,
        image_shape: Sequence[int],
        principal_point_px: Sequence[float] | None = None,
        up: Sequence[float] = (0.0, 1.0, 0.0),
    ) -> PinholeCamera:
        """A camera at ``position_mm`` aimed at ``target_mm`` (image v down, u to the right).

        ``principal_point_px`` is ``(u0, v0)``; default the image centre ``((cols-1)/2, (rows-1)/2)``.
        With Y up, a camera on +Z looking at the origin sees +X to the right (the convention of docs/conventions.md).
        """
        c = np.asarray(position_mm, dtype=np.float64)
        forward = np.asarray(target_mm, dtype=np.float64) - c
        norm = np.linalg.norm(forward)
        if norm == 0:
            raise ValueError("camera position and target coincide")
        forward /= norm
        right = np.cross(forward, np.asarray(up, dtype=np.float64))
        if np.linalg.norm(right) < 1e-9:
            raise ValueError("viewing direction is parallel to the up vector")
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        rows, cols = (int(n) for n in image_shape)
        u0, v0 = principal_point_px if principal_point_px is not None else ((cols - 1) / 2, (rows - 1) / 2)
        f_px = focal_length_mm / pixel_pitch_mm
        k = np.array([[f_px, 0.0, u0], [0.0, f_px, v0], [0.0, 0.0, 1.0]])
        rotation = np.stack([right, down, forward])
        matrix = k @ np.hstack([rotation, (-rotation @ c)[:, None]])
        return cls(matrix, (rows, cols))

    @property
    def image_shape(self) -> tuple[int, int]:
        return self._image_shape

    @property
    def centre_mm(self) -> np.ndarray:
        """Camera centre (the null vector of P), mm."""
        _, _, vt = np.linalg.svd(self.matrix)
        h = vt[-1]
        return h[:3] / h[3]

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        p = np.asarray(points_mm, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points_mm must be shaped (N, 3), got {p.shape}")
        h = p @ self.matrix[:, :3].T + self.matrix[:, 3]
        return h[:, :2] / h[:, 2:3]

    def as_rational(self) -> RationalMap:
        size = (MAX_DEGREE + 1,) * 3
        coeffs = [np.zeros(size) for _ in range(3)]
        for row, c in enumerate(coeffs):
            c[0, 0, 0] = self.matrix[row, 3]
            c[1, 0, 0], c[0, 1, 0], c[0, 0, 1] = self.matrix[row, :3]
        return RationalMap(*coeffs)

    def to_dict(self) -> dict:
        return {"model": "pinhole", "matrix": self.matrix.tolist(), "image_shape": list(self.image_shape)}

    @classmethod
    def from_dict(cls, data: dict) -> PinholeCamera:
        if data.get("model") != "pinhole":
            raise ValueError(f"not a pinhole camera: model = {data.get('model')!r}")
        return cls(np.asarray(data["matrix"]), data["image_shape"])

    def __repr__(self) -> str:
        return (
            f"PinholeCamera(centre_mm={np.round(self.centre_mm, 3).tolist()}, image_shape={self.image_shape})"
        )
