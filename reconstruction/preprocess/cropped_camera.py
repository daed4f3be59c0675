"""A camera model seen through a crop: the same projection, pixel coordinates shifted by the crop offset.

Calibrations are made on full-sensor images; the chain's ``crop`` step keeps a window whose first pixel
is ``(row0, col0)``. :class:`CroppedCamera` wraps any :class:`~reconstruction.cameras.base.Camera` so that it
matches the cropped images: ``u' = u - col0``, ``v' = v - row0``, and in rational form
``cu' = cu - col0 cw``, ``cv' = cv - row0 cw`` (exact: the projector kernels see the same map).
"""

from __future__ import annotations

import numpy as np

from reconstruction.cameras.base import Camera, RationalMap


class CroppedCamera:
    """``base`` with image coordinates relative to the crop window at ``offset_px = (row0, col0)``."""

    def __init__(self, base: Camera, offset_px: tuple[int, int], image_shape: tuple[int, int]) -> None:
        self.base = base
        self.offset_px = (int(offset_px[0]), int(offset_px[1]))
        self._shape = (int(image_shape[0]), int(image_shape[1]))

    @property
    def image_shape(self) -> tuple[int, int]:
        return self._shape

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        row0, col0 = self.offset_px
        return self.base.project(points_mm) - np.array([col0, row0], dtype=np.float64)

    def as_rational(self) -> RationalMap:
        row0, col0 = self.offset_px
        full = self.base.as_rational()
        return RationalMap(full.cu - col0 * full.cw, full.cv - row0 * full.cw, full.cw)

    def to_dict(self) -> dict:
        return {
            "model": "cropped",
            "base": self.base.to_dict(),
            "offset_px": list(self.offset_px),
            "image_shape": list(self._shape),
        }

    @classmethod
    def from_dict(cls, data: dict) -> CroppedCamera:
        """The inverse of :meth:`to_dict` (the base camera through ``reconstruction.cameras.io``)."""
        from reconstruction.cameras.io import camera_from_dict

        return cls(camera_from_dict(data["base"], "cropped camera's base"), tuple(data["offset_px"]),
                   tuple(data["image_shape"]))  # fmt: skip
