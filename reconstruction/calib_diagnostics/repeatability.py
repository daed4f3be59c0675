"""Repositioning precision of the calibration plate (thesis 4.1.2, 5.1), separated from detection noise.

The plate placed N times gives N images; every dot identified in all of them has N positions. Their
scatter (sigma x, y, r per dot, px and plate mm) is what the thesis mapped (figures 5.1b, 5.2). It mixes
two causes: the plate moving (a rigid motion: all dots of a plane move together, smoothly across the
plate) and the dot detector (each dot on its own). We separate them per plane and image: an affine map
from the dots' mean positions to the image's positions takes up the plate's motion (for a motion of a
fraction of a millimetre at 600 mm the projective part is negligible); what it leaves is the detector's
noise. With K dots on a plane, N images and 6 affine parameters per image, the residual variance per
coordinate is ``RSS / (2 N K - 2 K - 6 N + 6)`` (the mean positions and the affine maps' gauge counted).
The repositioning sigma is the per-dot scatter of the affine-predicted positions, less the share of the
detector noise the six parameters absorb (``6 / (2 K)`` of it per coordinate). Pixels become plate mm
through each plane's affine map from plate x, y (mm) to the mean image positions.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from reconstruction.calibration.plate import PLANE_NAMES
from reconstruction.calibration.view import PlateObservation
from reconstruction.cameras.errors import CalibrationError

MIN_IMAGES = 3
MIN_COMMON_DOTS = 10
ALTERNATIONS = 3  # mean positions <-> affine maps


@dataclass(frozen=True)
class RepeatabilityResult:
    """Per-dot scatter and its split into plate repositioning and detector noise."""

    plane: np.ndarray  # (K,)
    row: np.ndarray
    col: np.ndarray
    local_mm: np.ndarray  # (K, 3) plate frame
    mean_px: np.ndarray  # (K, 2)
    deviations_px: np.ndarray  # (N, K, 2) position minus the dot's mean
    sigma_px: np.ndarray  # (K, 3) sigma u, v, r of the raw positions
    sigma_mm: np.ndarray  # (K, 3) the same in plate mm (x, y, r)
    repositioning_sigma_mm: np.ndarray  # (K, 3) the rigid-motion share, plate mm (x, y, r)
    noise_px: float  # detector noise floor, per coordinate, px
    noise_mm: float
    n_images: int

    @property
    def repositioning_mm(self) -> tuple[float, float]:
        """Plate repositioning sigma (x, y) in mm, RMS over the dots."""
        s = self.repositioning_sigma_mm
        return float(np.sqrt(np.mean(s[:, 0] ** 2))), float(np.sqrt(np.mean(s[:, 1] ** 2)))

    @property
    def dominant(self) -> str:
        """``"repositioning"`` or ``"detection"``: which contributes more to the scatter."""
        rep = float(np.sqrt(np.mean(self.repositioning_sigma_mm[:, :2] ** 2)))
        return "repositioning" if rep > self.noise_mm else "detection"

    def summary(self) -> dict:
        rx, ry = self.repositioning_mm
        return {
            "images": self.n_images,
            "dots": int(self.plane.size),
            "sigma_r_px_median": float(np.median(self.sigma_px[:, 2])),
            "sigma_r_mm_median": float(np.median(self.sigma_mm[:, 2])),
            "repositioning_sigma_x_mm": rx,
            "repositioning_sigma_y_mm": ry,
            "detector_noise_px": self.noise_px,
            "detector_noise_mm": self.noise_mm,
            "dominant": self.dominant,
        }


def _affine(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Least-squares affine map (3, 2) with ``[src, 1] @ A ~ dst``."""
    a = np.hstack([src, np.ones((len(src), 1))])
    return np.linalg.lstsq(a, dst, rcond=None)[0]


def _apply(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.hstack([p, np.ones((len(p), 1))]) @ m


def repeatability(observations: Sequence[PlateObservation]) -> RepeatabilityResult:
    """Dot scatter over repeated placements (one observation per image; see the module docstring)."""
    observations = list(observations)
    if len(observations) < MIN_IMAGES:
        raise CalibrationError(
            f"repeatability: {len(observations)} images given, at least {MIN_IMAGES} are needed"
        )
    common = set(observations[0].dots.keys())
    for o in observations[1:]:
        common &= set(o.dots.keys())
    keys = sorted(common)
    if len(keys) < MIN_COMMON_DOTS:
        raise CalibrationError(
            f"repeatability: only {len(keys)} dots were identified in all {len(observations)} images, at "
            f"least {MIN_COMMON_DOTS} are needed (check the images: plate in view and in focus?)"
        )
    n, k = len(observations), len(keys)
    pos = np.empty((n, k, 2))
    for i, o in enumerate(observations):
        index = {key: j for j, key in enumerate(o.dots.keys())}
        pos[i] = o.image_px[[index[key] for key in keys]]
    first = observations[0]
    index0 = {key: j for j, key in enumerate(first.dots.keys())}
    rows0 = [index0[key] for key in keys]
    plane = first.dots.plane[rows0]
    local = first.dots.local_mm[rows0]

    mean = pos.mean(axis=0)
    predicted = np.empty_like(pos)
    rss, dof = 0.0, 0
    mm_per_px = np.empty(k)
    jac_inv = np.empty((k, 2, 2))
    for p in np.unique(plane):
        sel = np.flatnonzero(plane == p)
        if sel.size < MIN_COMMON_DOTS:
            raise CalibrationError(
                f"repeatability: {sel.size} common dots on the {PLANE_NAMES[p]} plane, at least "
                f"{MIN_COMMON_DOTS} are needed for its motion fit"
            )
        m = mean[sel]
        for _ in range(ALTERNATIONS):
            maps = [_affine(m, pos[i, sel]) for i in range(n)]
            # new means: each image's positions mapped back through its map, averaged
            back = []
            for i in range(n):
                lin, off = maps[i][:2], maps[i][2]
                back.append((pos[i, sel] - off) @ np.linalg.inv(lin))
            m = np.mean(back, axis=0)
        for i in range(n):
            predicted[i, sel] = _apply(_affine(m, pos[i, sel]), m)
        rss += float(np.sum((pos[:, sel] - predicted[:, sel]) ** 2))
        dof += 2 * n * sel.size - 2 * sel.size - 6 * n + 6
        jac = _affine(local[sel, :2], m)[:2].T  # d(u, v) / d(x, y)
        jac_inv[sel] = np.linalg.inv(jac)
        mm_per_px[sel] = 1.0 / np.sqrt(abs(np.linalg.det(jac)))
        mean[sel] = m
    noise_px = float(np.sqrt(rss / dof))

    deviations = pos - pos.mean(axis=0)
    dev_mm = np.einsum("kab,nkb->nka", jac_inv, deviations)
    motion = predicted - predicted.mean(axis=0)
    motion_mm = np.einsum("kab,nkb->nka", jac_inv, motion)
    counts = np.array([np.count_nonzero(plane == plane[j]) for j in range(k)])
    absorbed_mm2 = (noise_px * mm_per_px) ** 2 * 3.0 / counts  # 6 parameters over 2 K coordinates

    def sig(d: np.ndarray, correction: np.ndarray | float = 0.0) -> np.ndarray:
        var = np.var(d, axis=0, ddof=1) - np.asarray(correction)[..., None]
        sx, sy = np.sqrt(np.clip(var, 0, None)).T
        return np.stack([sx, sy, np.hypot(sx, sy)], axis=1)

    return RepeatabilityResult(
        plane=plane,
        row=first.dots.row[rows0],
        col=first.dots.col[rows0],
        local_mm=local,
        mean_px=pos.mean(axis=0),
        deviations_px=deviations,
        sigma_px=sig(deviations),
        sigma_mm=sig(dev_mm),
        repositioning_sigma_mm=sig(motion_mm, absorbed_mm2),
        noise_px=noise_px,
        noise_mm=float(noise_px * np.median(mm_per_px)),
        n_images=n,
    )
