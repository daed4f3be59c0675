"""Fit a pinhole camera to calibration points: normalised DLT, then robust nonlinear refinement."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import least_squares

from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.fit_report import FitReport
from reconstruction.cameras.pinhole import PinholeCamera
from reconstruction.robust import bisquare_weights, residual_scale

MIN_RESIDUAL_SCALE_PX = 0.02
ROBUST_ROUNDS = 4


def _normaliser(points: np.ndarray) -> np.ndarray:
    """Similarity moving ``points`` (N, D) to zero mean and RMS distance sqrt(D) (Hartley)."""
    d = points.shape[1]
    centre = points.mean(axis=0)
    rms = np.sqrt(np.mean(np.sum((points - centre) ** 2, axis=1)))
    s = np.sqrt(d) / rms if rms > 0 else 1.0
    t = np.eye(d + 1)
    t[:d, :d] *= s
    t[:d, d] = -s * centre
    return t


def dlt_matrix(world_mm: np.ndarray, image_px: np.ndarray) -> np.ndarray:
    """The 3x4 projection matrix minimising the algebraic error (normalised direct linear transform)."""
    tw, ti = _normaliser(world_mm), _normaliser(image_px)
    xw = np.hstack([world_mm, np.ones((world_mm.shape[0], 1))]) @ tw.T
    xi = np.hstack([image_px, np.ones((image_px.shape[0], 1))]) @ ti.T
    rows = []
    for x, (u, v, _) in zip(xw, xi, strict=True):
        rows.append(np.concatenate([x, np.zeros(4), -u * x]))
        rows.append(np.concatenate([np.zeros(4), x, -v * x]))
    _, _, vt = np.linalg.svd(np.asarray(rows))
    p = vt[-1].reshape(3, 4)
    return np.linalg.inv(ti) @ p @ tw


def fit_pinhole(
    world_mm: np.ndarray, image_px: np.ndarray, image_shape: Sequence[int]
) -> tuple[PinholeCamera, FitReport]:
    """A pinhole camera from >= 6 non-coplanar points: DLT start, reprojection error minimised with
    Tukey-bisquare reweighting (outliers get weight 0)."""
    world = np.asarray(world_mm, dtype=np.float64)
    image = np.asarray(image_px, dtype=np.float64)
    if world.shape[0] < 6:
        raise CalibrationError(f"a pinhole camera needs at least 6 points, got {world.shape[0]}")
    centred = world - world.mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False)
    if singular[-1] <= 1e-9 * singular[0]:
        raise CalibrationError("a pinhole camera cannot be fitted to coplanar points: use both plate planes")
    p0 = dlt_matrix(world, image)
    # fix the projective scale by P[2, 3] = 1 (the depth of the world origin; it is in front of the camera)
    fixed = abs(p0[2, 3]) > 1e-9 * np.abs(p0).max()
    p0 = p0 / p0[2, 3] if fixed else p0 / np.abs(p0).max()
    homog = np.hstack([world, np.ones((world.shape[0], 1))])

    def unpack(x: np.ndarray) -> np.ndarray:
        return np.append(x, 1.0).reshape(3, 4) if fixed else x.reshape(3, 4)

    def residuals(x: np.ndarray, sw: np.ndarray) -> np.ndarray:
        h = homog @ unpack(x).T
        return ((h[:, :2] / h[:, 2:3] - image) * sw[:, None]).ravel()

    def jacobian(x: np.ndarray, sw: np.ndarray) -> np.ndarray:
        h = homog @ unpack(x).T
        n = homog.shape[0]
        jac = np.zeros((n, 2, 12))
        for axis in range(2):  # d(h_axis / h_2) / dP
            jac[:, axis, 4 * axis : 4 * axis + 4] = homog / h[:, 2:3]
            jac[:, axis, 8:12] = -homog * (h[:, axis] / h[:, 2] ** 2)[:, None]
        jac *= sw[:, None, None]
        return jac.reshape(2 * n, 12)[:, : x.size]

    x = p0.ravel()[:11] if fixed else p0.ravel()
    weights = np.ones(world.shape[0])
    for _ in range(ROBUST_ROUNDS):
        sw = np.sqrt(weights)
        x = least_squares(residuals, x, jac=jacobian, args=(sw,), method="lm", xtol=1e-15, ftol=1e-15).x
        norms = np.linalg.norm(residuals(x, np.ones_like(weights)).reshape(-1, 2), axis=1)
        new = bisquare_weights(norms, max(residual_scale(norms, 2), MIN_RESIDUAL_SCALE_PX))
        if np.allclose(new, weights, atol=1e-6):
            break
        weights = new
    camera = PinholeCamera.from_matrix(unpack(x), image_shape)
    return camera, FitReport(residuals_px=image - camera.project(world), weights=weights)
