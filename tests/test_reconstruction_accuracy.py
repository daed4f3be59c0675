"""Reconstructions in the experiment's optics from closed-form images: no banding, SIRT that improves.

Images are line integrals of analytic objects along the pinhole cameras' rays (averaged over 2 x 2
points per pixel), computed here, not by the project's projector or renderer.
"""

from functools import cache

import numpy as np
from scipy.special import erf
from test_projector_accuracy import camera, rays

from reconstruction import Grid, quality, reconstruct

GRID = Grid((-4, 4), (-4, 4), (-4, 4), voxels_per_mm=8)  # 64^3 voxels of 0.875 px
THETAS_DEG = np.linspace(-60, 60, 13)
IMAGE_SHAPE = (72, 100)
TUBES = ((-1.5, 0.0, 0.8), (1.5, 1.0, 0.6))  # (x, z, sigma) mm of Gaussian tubes along y
BLOBS = ((-1.5, 1.0, 0.5, 0.9), (1.0, -1.5, -1.0, 0.7), (0.5, 1.5, 1.5, 0.5), (0.0, -0.5, 0.0, 1.0))


def tube_image(cam, x, z, sigma, y_lo, y_hi, h):
    """Line integral (voxel units) of ``exp(-((X - x)^2 + (Z - z)^2) / 2 sigma^2)`` for y_lo <= Y <= y_hi."""
    d = rays(cam, sub=2)
    c = cam.centre_mm
    q = np.array([c[0] - x, c[2] - z])
    dxz = d[..., [0, 2]]
    s = np.linalg.norm(dxz, axis=-1)
    qd = dxz @ q
    t_star = -qd / s**2
    d_min2 = q @ q - qd**2 / s**2
    with np.errstate(divide="ignore"):
        t1, t2 = (y_lo - c[1]) / d[..., 1], (y_hi - c[1]) / d[..., 1]
    t_lo, t_hi = np.minimum(t1, t2), np.maximum(t1, t2)
    k = s / (np.sqrt(2) * sigma)
    span = erf(k * (t_hi - t_star)) - erf(k * (t_lo - t_star))
    return (np.exp(-d_min2 / (2 * sigma**2)) * sigma * np.sqrt(np.pi / 2) / s * span).mean(axis=-1) / h


def blob_images(cam, h):
    d = rays(cam, sub=2)
    total = 0.0
    for x, y, z, sigma in BLOBS:
        q = np.array([x, y, z]) - cam.centre_mm
        perp2 = q @ q - (d @ q) ** 2
        total = total + np.sqrt(2 * np.pi) * sigma * np.exp(-perp2 / (2 * sigma**2))
    return total.mean(axis=-1) / h


@cache
def setup(obj):
    cams = [camera(t, IMAGE_SHAPE) for t in THETAS_DEG]
    x, y, z = GRID.centres_mm()
    h = GRID.spacing_mm
    if obj == "tubes":
        truth = sum(np.exp(-((x - a) ** 2 + (z - b) ** 2) / (2 * s**2)) for a, b, s in TUBES)
        images = [sum(tube_image(cam, a, b, s, *GRID.y_mm, h) for a, b, s in TUBES) for cam in cams]
    else:
        truth = sum(
            np.exp(-((x - a) ** 2 + (y - b) ** 2 + (z - c) ** 2) / (2 * s**2)) for a, b, c, s in BLOBS
        )
        images = [blob_images(cam, h) for cam in cams]
    return cams, truth.astype(np.float32), images


def banding(volume, margin=8):
    """rms over y of the slices' totals relative to their mean (slices ``margin`` from the ends)."""
    totals = volume.sum(axis=(0, 2), dtype=np.float64)[margin:-margin]
    return float(totals.std() / totals.mean())


def test_a_y_invariant_flame_reconstructs_without_banding():
    cams, truth, images = setup("tubes")
    volume = reconstruct(images, cams, GRID, method="mart", iterations=5, progress=False)
    assert banding(volume) < 0.003
    assert quality(volume, truth) > 0.95


def test_sirt_improves_with_iterations_in_the_experiments_optics():
    cams, truth, images = setup("blobs")
    q = []
    volume = None

    def keep(done, vol):
        if done in (3, 5, 10, 20):
            q.append(quality(vol, truth))

    volume = reconstruct(images, cams, GRID, method="sirt", iterations=20, progress=False, on_iteration=keep)
    assert volume.any()
    assert all(b >= a for a, b in zip(q, q[1:], strict=False)), q
    assert q[-1] > q[0] + 0.01, q
