"""A camera fitted in a plate's own frame, used in the global frame through the plate's pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from reconstruction.camera import MAX_DEGREE, RationalMap


@dataclass(frozen=True)
class PlatePose:
    """A rigid pose: ``global = local @ rotation.T + origin_mm`` (any rotation, not only a yaw)."""

    rotation: np.ndarray  # (3, 3)
    origin_mm: np.ndarray  # (3,)

    @classmethod
    def from_placement(cls, placement) -> PlatePose:
        return cls(np.asarray(placement.rotation, dtype=np.float64), np.asarray(placement.origin_mm, float))

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> PlatePose:
        """From ``(rx, ry, rz, tx, ty, tz)``: a rotation vector (rad) and a translation (mm)."""
        return cls(Rotation.from_rotvec(vector[:3]).as_matrix(), np.asarray(vector[3:], dtype=np.float64))

    def to_vector(self) -> np.ndarray:
        return np.concatenate([Rotation.from_matrix(self.rotation).as_rotvec(), self.origin_mm])

    def to_global(self, local_mm: np.ndarray) -> np.ndarray:
        return np.asarray(local_mm, dtype=np.float64) @ self.rotation.T + self.origin_mm

    def to_local(self, global_mm: np.ndarray) -> np.ndarray:
        return (np.asarray(global_mm, dtype=np.float64) - self.origin_mm) @ self.rotation

    @property
    def yaw_deg(self) -> float:
        """The turn about +Y (degrees) of the plate normal."""
        n = self.rotation[:, 2]
        return float(np.degrees(np.arctan2(n[0], n[2])))

    def to_dict(self) -> dict:
        return {"rotation": self.rotation.tolist(), "origin_mm": self.origin_mm.tolist()}


def _monomials(points: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    terms = [(a, b, c) for a in range(4) for b in range(4) for c in range(4) if a + b + c <= MAX_DEGREE]
    cols = [points[:, 0] ** a * points[:, 1] ** b * points[:, 2] ** c for a, b, c in terms]
    return np.stack(cols, axis=1), terms


class FramedCamera:
    """``local`` (a camera whose world is a plate's frame) seen from the global frame via ``pose``.

    A polynomial in a rotated frame is a polynomial of the same total degree in the global one, so
    :meth:`as_rational` is exact for a local polynomial of order <= 3 with ``cw = 1``: its coefficients
    are solved from projections at 40 points around the pose (20 unknowns per axis).
    """

    def __init__(self, local, pose: PlatePose) -> None:
        self.local = local
        self.pose = pose

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.local.image_shape

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        return self.local.project(self.pose.to_local(points_mm))

    def as_rational(self) -> RationalMap:
        local_map = self.local.as_rational()
        if not np.allclose(local_map.cw.ravel()[1:], 0.0) or getattr(self.local, "order", 99) > MAX_DEGREE:
            raise ValueError("FramedCamera.as_rational needs a local polynomial camera of order <= 3")
        rng = np.random.default_rng(0)
        pts = self.pose.origin_mm + rng.uniform(-30.0, 30.0, (60, 3))
        design, terms = _monomials(pts)
        uv = self.project(pts)
        coeffs = np.linalg.lstsq(design, uv, rcond=None)[0]
        cu, cv = np.zeros((4, 4, 4)), np.zeros((4, 4, 4))
        for (a, b, c), (bu, bv) in zip(terms, coeffs, strict=True):
            cu[a, b, c], cv[a, b, c] = bu, bv
        cw = np.zeros((4, 4, 4))
        cw[0, 0, 0] = 1.0
        return RationalMap(cu, cv, cw)

    def to_dict(self) -> dict:
        return {"model": "framed", "local": self.local.to_dict(), "pose": self.pose.to_dict()}
