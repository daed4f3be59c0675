"""The gauge of self-calibration: a motion common to all views cannot be observed.

Moving or scaling the whole volume and every camera together changes no image, so corrections fitted
from disparities are defined only up to such a motion. We fix it by removing, from the set of
per-view corrections, the image displacements that one small similarity motion of the world
(translation ``t``, rotation ``w``, scale ``s`` about a centre ``c``)::

    dX(X) = t + w x (X - c) + s (X - c)

would cause, fitted over all views by least squares with robust weights per view (Tukey bisquare on
each view's residual RMS), so that one badly calibrated view does not drag the others: the remaining
corrections have zero "rigid mean". With shift-only corrections (order 0) only ``t`` is removed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from reconstruction.cameras.base import Camera
from reconstruction.robust import bisquare_weights

GAUGE_FLOOR_PX = 0.05  # residual scale floor: views within this of the common motion are never rejected
GAUGE_ITERATIONS = 20
JACOBIAN_STEP_MM = 1e-3


def projection_jacobians(camera: Camera, points_mm: np.ndarray) -> np.ndarray:
    """``d(u, v) / d(x, y, z)`` (N, 2, 3) by central differences."""
    jac = np.empty((points_mm.shape[0], 2, 3))
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = JACOBIAN_STEP_MM
        jac[:, :, axis] = (camera.project(points_mm + step) - camera.project(points_mm - step)) / (
            2 * JACOBIAN_STEP_MM
        )
    return jac


MOTIONS = ("translation", "similarity", "affine")


def motion_basis(points_mm: np.ndarray, centre_mm: np.ndarray, motion: str) -> np.ndarray:
    """World displacement per unit motion parameter, (N, 3, P).

    ``translation``: 3 parameters; ``similarity``: + rotation (3) and scale (1); ``affine``: translation
    and the full 3 x 3 linear map about ``centre_mm`` (12).
    """
    if motion not in MOTIONS:
        raise ValueError(f"motion = {motion!r}: must be one of {', '.join(MOTIONS)}")
    r = points_mm - centre_mm
    n = points_mm.shape[0]
    cols = [np.broadcast_to(np.eye(3)[:, k], (n, 3)) for k in range(3)]
    if motion == "similarity":
        for k in range(3):
            cols.append(np.cross(np.eye(3)[k], r))
        cols.append(r)
    elif motion == "affine":
        for row in range(3):
            for col in range(3):
                column = np.zeros((n, 3))
                column[:, row] = r[:, col]
                cols.append(column)
    return np.stack(cols, axis=2)


def common_motion(
    displacements_px: Sequence[np.ndarray],
    jacobians: Sequence[np.ndarray],
    points_mm: np.ndarray,
    point_weights: np.ndarray,
    motion: str = "similarity",
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """The part of per-view displacements that a common world motion explains.

    ``displacements_px[k]`` (N, 2): view k's correction at the projections of ``points_mm`` (N, 3);
    ``jacobians[k]`` (N, 2, 3); ``point_weights`` (N,). Returns (per-view gauge displacement (N, 2),
    motion parameters, per-view robust weights).
    """
    w = np.asarray(point_weights, dtype=np.float64)
    w = w / w.sum()
    basis = motion_basis(points_mm, np.average(points_mm, axis=0, weights=w), motion)
    rows = [np.einsum("nij,njp->nip", jac, basis) for jac in jacobians]  # (N, 2, P) per view
    params = np.zeros(basis.shape[2])

    def view_weights(p):
        residual = np.array(
            [
                np.sqrt(np.sum(w[:, None] * (d - r @ p) ** 2))
                for d, r in zip(displacements_px, rows, strict=True)
            ]
        )
        return bisquare_weights(residual, max(float(np.median(residual)) / 0.6745, GAUGE_FLOOR_PX))

    # the weights start from "no common motion": with few views, a least-squares start would let one
    # corrected view's shift be explained by a world translation and spread over all views
    view_w = view_weights(params)
    for _ in range(GAUGE_ITERATIONS):
        a = np.concatenate(
            [
                (r * np.sqrt(w * vw)[:, None, None]).reshape(-1, r.shape[2])
                for r, vw in zip(rows, view_w, strict=True)
            ]
        )
        b = np.concatenate(
            [(d * np.sqrt(w * vw)[:, None]).ravel() for d, vw in zip(displacements_px, view_w, strict=True)]
        )
        new = np.linalg.lstsq(a, b, rcond=None)[0]
        view_w = view_weights(new)
        done = np.allclose(new, params, atol=1e-9)
        params = new
        if done:
            break
    return [r @ params for r in rows], params, view_w
