"""Renderer: photometry, geometry through camera.project, Gaussian spread, noise; not the projector."""

import numpy as np
import pytest
from recon_setup import arc_cameras

from reconstruction import Grid, Projector
from reconstruction.cameras.pinhole import PinholeCamera
from reconstruction.projectors.matrix_free import footprint
from sim.line_integral import line_integrals, lines_of_sight, subpixel_uv
from sim.render import render

GRID = Grid((-1, 1), (-1, 1), (-1, 1), voxels_per_mm=8)


class ShiftedCamera:
    """Any model with project() and image_shape renders: a pinhole whose image is shifted by 3.3 px."""

    def __init__(self, base):
        self.base = base
        self.image_shape = base.image_shape

    def project(self, points_mm):
        return self.base.project(points_mm) + np.array([3.3, -1.7])


def test_total_intensity_is_kept_for_a_volume_at_the_grid_centre():
    x, y, z = GRID.centres_mm()
    vol = np.exp(-(x**2 + y**2 + z**2) / 0.2).astype(np.float32)
    vol[vol < 0.05] = 0
    for img in render(vol, GRID, arc_cameras(3, image_shape=(100, 100))):
        assert img.sum() == pytest.approx(vol.sum(), rel=2e-3)  # the rays' and steps' quadrature


def test_a_blob_total_falls_with_the_square_of_the_magnification():
    """Line-integral photometry: a blob nearer the camera leaves more light in the image, by the square of
    its magnification relative to the grid centre (a voxel model deposits the same total at any depth)."""
    grid = Grid((-1, 1), (-1, 1), (-1.5, 1.5), voxels_per_mm=8)
    camera = PinholeCamera.look_at(
        (0.0, 0.0, 40.0),
        (0.0, 0.0, 0.0),
        focal_length_mm=1.0,
        pixel_pitch_mm=0.0025,
        image_shape=(80, 80),
        principal_point_px=(40, 40),
    )
    x, y, z = grid.centres_mm()
    totals = []
    for z0 in (-0.7, 0.0, 0.7):
        vol = np.exp(-(x**2 + y**2 + (z - z0) ** 2) / 0.2).astype(np.float32)
        expected = float((vol * (40.0 / (40.0 - z)) ** 2).sum())  # grid centre at z = 0, depth 40 mm
        total = float(render(vol, grid, [camera])[0].sum())
        assert total == pytest.approx(expected, rel=2e-3)
        totals.append(total)
    assert totals[2] / totals[0] == pytest.approx((40.7 / 39.3) ** 2, rel=2e-3)  # 7.2 % more, nearer


def test_a_voxel_renders_where_the_camera_projects_it_with_the_gaussian_spread():
    cam = ShiftedCamera(arc_cameras(1, arc_deg=0.0, image_shape=(100, 100))[0])
    vol = GRID.zeros()
    vol[5, 9, 8] = 1.0
    img = render(vol, GRID, [cam], sigma_px=0.8)[0]
    rows, cols = np.indices(img.shape)
    total = img.sum()
    centroid = np.array([(cols * img).sum(), (rows * img).sum()]) / total
    centre = np.array([[GRID.axis_mm(0)[5], GRID.axis_mm(1)[9], GRID.axis_mm(2)[8]]])
    assert centroid == pytest.approx(cam.project(centre)[0], abs=0.02)
    # spread: trilinear upsampling spreads the voxel over its neighbours, then the Gaussian
    var_u = (((cols - centroid[0]) ** 2) * img).sum() / total
    assert 0.8**2 < var_u < 0.8**2 + 1.5**2


@pytest.mark.integration  # compiles the projector kernels to compare with them
def test_render_is_not_the_projector():
    """The data model differs from the reconstruction's operator (no inverse crime)."""
    x, y, z = GRID.centres_mm()
    vol = ((x**2 + z**2) < 0.5).astype(np.float32)
    cams = arc_cameras(2, image_shape=(100, 100))
    rendered = render(vol, GRID, cams)
    projected = Projector(cams, GRID).forward(vol)
    for cam, a, b in zip(cams, rendered, projected, strict=True):
        # the renderer deposits a voxel's value once; the projector its projected area (px^2) times it
        area = footprint(cam, GRID, [[0.0, 0.0, 0.0]])[0, 3]
        assert a.sum() * area == pytest.approx(b.sum(), rel=2e-3)
        assert np.abs(a - b).max() > 0.02 * b.max()


def test_noise_is_gaussian_with_the_asked_fraction_of_the_maximum():
    vol = GRID.zeros()
    vol[8, 8, 8] = 1.0
    cam = arc_cameras(1, arc_deg=0.0, image_shape=(200, 200))
    clean = render(vol, GRID, cam)[0]
    noisy = render(vol, GRID, cam, noise=0.05, rng=np.random.default_rng(3))[0]
    diff = (noisy - clean)[:50, :50]
    assert diff.std() == pytest.approx(0.05 * clean.max(), rel=0.05)
    assert abs(diff.mean()) < 0.01 * clean.max()


def test_bad_render_options():
    with pytest.raises(ValueError, match="sigma_px"):
        render(GRID.zeros(), GRID, arc_cameras(1), sigma_px=0)


def test_pixels_are_the_closed_form_line_integrals_of_a_gaussian_blob():
    """Each pixel is the mean over its sub-pixel rays of the blob's line integral, sigma sqrt(2 pi)
    exp(-d^2 / 2 sigma^2) at the ray's distance d from the centre, at any depth of the grid. The field is
    the trilinear interpolant of the blob's samples: 16 voxels/mm keep its own error (h^2 / 8 sigma^2 per
    axis, 0.6 % of the peak) under the 1 % asked (at 8 voxels/mm it is 2.6 %)."""
    grid = Grid((-1.6, 1.6), (-1.6, 1.6), (-3.5, 3.5), voxels_per_mm=16)
    camera = PinholeCamera.look_at(
        (0.0, 0.0, 40.0),
        (0.0, 0.0, 0.0),
        focal_length_mm=1.0,
        pixel_pitch_mm=0.0025,
        image_shape=(60, 60),
        principal_point_px=(30, 30),
    )
    sigma = 0.4
    x, y, z = grid.centres_mm()
    uv = subpixel_uv(camera.image_shape, 2)
    rays = lines_of_sight(camera, uv, np.zeros(3), 5.0)
    for centre in ((0.0, 0.0, -1.5), (0.3, -0.2, 0.0), (0.0, 0.4, 1.5)):
        c = np.asarray(centre)
        vol = np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) / (2 * sigma**2)).astype(
            np.float32
        )
        image = line_integrals(vol[None], grid, camera)[0, 0]
        w = c - rays.origin
        d2 = np.sum(w * w, axis=1) - np.sum(w * rays.direction, axis=1) ** 2
        exact = (sigma * np.sqrt(2 * np.pi) * np.exp(-d2 / (2 * sigma**2))).reshape(60, 60, 4).mean(axis=2)
        assert np.abs(image - exact).max() < 0.01 * exact.max()
