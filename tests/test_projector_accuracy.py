"""The projector against closed-form line integrals: face-on slabs, Gaussian blobs, no banding.

The truth is computed here from the geometry of the pinhole cameras (rays from the camera centre),
not by any projector or renderer of the project. Pixel values are line integrals in units of the
voxel size, averaged over the pixel (reconstruction.projectors.matrix_free).
"""

import numpy as np
import pytest

from reconstruction import Grid, PinholeCamera, Projector

DISTANCE_MM = 600.0
DEPTHS_MM = (-20.0, -10.0, 0.0, 10.0, 20.0)


def camera(theta_deg, image_shape=(400, 640)):
    """The experiment's optics: 84 mm lens, 20 um pixels, 600 mm from the axis (about 7 px/mm)."""
    t = np.radians(theta_deg)
    return PinholeCamera.look_at(
        (DISTANCE_MM * np.sin(t), 0, DISTANCE_MM * np.cos(t)),
        (0, 0, 0),
        focal_length_mm=84.0,
        pixel_pitch_mm=0.02,
        image_shape=image_shape,
    )


def rays(cam, sub=4, window=None):
    """Unit directions (rows, cols, sub*sub, 3) of rays through ``sub x sub`` points of every pixel
    (of the pixels ``window = (r0, r1, c0, c1)`` only, if given)."""
    rows, cols = cam.image_shape
    r0, r1, c0, c1 = window or (0, rows, 0, cols)
    offsets = (np.arange(sub) + 0.5) / sub - 0.5
    du, dv = np.meshgrid(offsets, offsets)
    v, u = np.mgrid[r0:r1, c0:c1].astype(float)
    uu = u[:, :, None] + du.ravel()
    vv = v[:, :, None] + dv.ravel()
    pix = np.stack([uu, vv, np.ones_like(uu)], axis=-1)
    d = pix @ np.linalg.inv(cam.matrix[:, :3]).T
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def blob_image(cam, centre, sigma_mm, h, window=None):
    """Pixel-averaged line integral (in voxel units) of ``exp(-|r - centre|^2 / 2 sigma^2)``."""
    d = rays(cam, window=window)
    q = np.asarray(centre) - cam.centre_mm
    along = d @ q
    perp2 = q @ q - along**2
    return (np.sqrt(2 * np.pi) * sigma_mm * np.exp(-perp2 / (2 * sigma_mm**2))).mean(axis=-1) / h


@pytest.mark.parametrize("voxels_per_mm", [8.0, 4.0])  # 0.875 and 1.75 px per voxel
def test_uniform_slab_seen_face_on_is_uniform_at_every_depth(voxels_per_mm):
    h = 1.0 / voxels_per_mm
    cam = camera(0.0)
    d = rays(cam, sub=1)[:, :, 0]
    sec = 1.0 / np.abs(d[:, :, 2])  # a one-voxel slab's line integral, in voxel units: 1 / cos
    for z in DEPTHS_MM:
        grid = Grid((-12, 12), (-12, 12), (z - h / 2, z + h / 2), voxels_per_mm=voxels_per_mm)
        image = Projector([cam], grid).forward(np.ones(grid.shape, np.float32))[0]
        m = 7.0 * DISTANCE_MM / (DISTANCE_MM - z)  # px per mm at the slab
        r0, c0 = 200 - int(10 * m), 320 - int(10 * m)
        interior = (image / sec)[r0:-r0, c0:-c0]
        assert np.ptp(interior) < 0.005 * interior.mean(), (z, np.ptp(interior))
        assert interior.mean() == pytest.approx(1.0, abs=0.002)


@pytest.mark.parametrize("theta_deg", [0.0, 35.0, 60.0])
def test_gaussian_blob_projects_to_its_line_integral_at_every_depth(theta_deg):
    sigma, h = 0.6, 0.125
    cam = camera(theta_deg, image_shape=(400, 640))
    for z in DEPTHS_MM:
        for x in (-15.0, 0.0, 15.0):
            centre = np.array([x, 3.0, z])
            grid = Grid((x - 3, x + 3), (0, 6), (z - 3, z + 3), voxels_per_mm=1 / h)
            gx, gy, gz = grid.centres_mm()
            vol = np.exp(-((gx - x) ** 2 + (gy - 3) ** 2 + (gz - z) ** 2) / (2 * sigma**2))
            u, v = np.round(cam.project(centre[None])[0]).astype(int)
            window = (v - 25, v + 26, u - 25, u + 26)  # +-6 sigma
            image = Projector([cam], grid).forward(vol)[0][window[0] : window[1], window[2] : window[3]]
            truth = blob_image(cam, centre, sigma, h, window)
            error = np.abs(image - truth).max() / truth.max()
            assert error < 0.01, (theta_deg, x, z, error)
