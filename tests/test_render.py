"""Renderer: photometry, geometry through camera.project, Gaussian spread, noise; not the projector."""

import numpy as np
import pytest
from recon_setup import arc_cameras

from reconstruction import Grid, Projector
from reconstruction.projector import footprint
from sim.render import render

GRID = Grid((-1, 1), (-1, 1), (-1, 1), voxels_per_mm=8)


class ShiftedCamera:
    """Any model with project() and image_shape renders: a pinhole whose image is shifted by 3.3 px."""

    def __init__(self, base):
        self.base = base
        self.image_shape = base.image_shape

    def project(self, points_mm):
        return self.base.project(points_mm) + np.array([3.3, -1.7])


def test_total_intensity_is_kept_for_a_volume_inside_the_view():
    x, y, z = GRID.centres_mm()
    vol = np.exp(-(x**2 + y**2 + z**2) / 0.2).astype(np.float32)
    vol[vol < 0.05] = 0
    for img in render(vol, GRID, arc_cameras(3, image_shape=(100, 100))):
        assert img.sum() == pytest.approx(vol.sum(), rel=1e-4)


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
