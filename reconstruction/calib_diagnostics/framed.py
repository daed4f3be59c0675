"""A camera fitted in a plate's own frame, used in the global frame through the plate's pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from reconstruction.cameras.base import MAX_DEGREE, RationalMap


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


def _total_degree_terms() -> list[tuple[int, int, int]]:
    return [(a, b, c) for a in range(4) for b in range(4) for c in range(4) if a + b + c <= MAX_DEGREE]


class FramedCamera:
    """``local`` (a camera whose world is a plate's frame) seen from the global frame via ``pose``.

    A polynomial in a rotated and shifted frame is a polynomial of the same total degree in the global
    one, so :meth:`as_rational` is exact for a local rational map (polynomial or rational camera) whose
    numerators and denominator have total degree <= 3: each of the three polynomials is solved from its
    values at 60 points around the pose (20 unknowns each).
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
        terms = _total_degree_terms()
        parts = (local_map.cu, local_map.cv, local_map.cw)
        mask = np.zeros((4, 4, 4), dtype=bool)
        for t in terms:
            mask[t] = True
        if any(np.any(part[~mask] != 0.0) for part in parts):
            raise ValueError("FramedCamera.as_rational needs a local camera of total degree <= 3")
        pts = self.pose.origin_mm + np.random.default_rng(0).uniform(-30.0, 30.0, (60, 3))
        local = self.pose.to_local(pts)
        design = np.stack([pts[:, 0] ** a * pts[:, 1] ** b * pts[:, 2] ** c for a, b, c in terms], axis=1)
        local_design = np.stack(
            [local[:, 0] ** a * local[:, 1] ** b * local[:, 2] ** c for a, b, c in terms], axis=1
        )
        values = np.stack([local_design @ np.array([part[t] for t in terms]) for part in parts], axis=1)
        coeffs = np.linalg.lstsq(design, values, rcond=None)[0]
        out = [np.zeros((4, 4, 4)) for _ in parts]
        for t, row in zip(terms, coeffs, strict=True):
            for arr, value in zip(out, row, strict=True):
                arr[t] = value
        return RationalMap(*out)

    def to_dict(self) -> dict:
        return {"model": "framed", "local": self.local.to_dict(), "pose": self.pose.to_dict()}

    @classmethod
    def from_dict(cls, data: dict) -> FramedCamera:
        from reconstruction.cameras.io import camera_from_dict

        if data.get("model") != "framed":
            raise ValueError(f"not a framed camera: model = {data.get('model')!r}")
        pose = data["pose"]
        rotation = np.asarray(pose["rotation"], dtype=np.float64)
        if rotation.shape != (3, 3) or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-9):
            raise ValueError("framed camera: pose.rotation must be a 3x3 rotation matrix")
        return cls(
            camera_from_dict(data["local"], "framed camera local"),
            PlatePose(rotation, np.asarray(pose["origin_mm"], dtype=np.float64).reshape(3)),
        )
