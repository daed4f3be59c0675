"""Matrix-free projector: adjointness, footprint rule, any rational camera, bounds, masks, errors."""

import numpy as np
import pytest
from recon_setup import arc_cameras

from reconstruction import Grid, PinholeCamera, Projector, RationalMap, ReconstructionError
from reconstruction.projectors.matrix_free import footprint

GRID64 = Grid((-4, 4), (-4, 4), (-4, 4), voxels_per_mm=8)  # 64^3


class CubicCamera:
    """A camera given by its rational map with ``cw = 1`` and cubic numerators (Soloff-like)."""

    def __init__(self, base: PinholeCamera, distortion: float = 2e-3):
        p = base.matrix / base.matrix[2, 3]  # w ~ 1 near the origin
        cu, cv, cw = (np.zeros((4, 4, 4)) for _ in range(3))
        for c, row in ((cu, 0), (cv, 1)):
            c[0, 0, 0] = p[row, 3]
            c[1, 0, 0], c[0, 1, 0], c[0, 0, 1] = p[row, :3]
        cu[3, 0, 0], cu[1, 2, 0], cu[1, 1, 1] = distortion, -distortion, 0.5 * distortion
        cv[0, 3, 0], cv[2, 1, 0], cv[0, 1, 2] = distortion, distortion, -0.5 * distortion
        cw[0, 0, 0] = 1.0
        self._rational = RationalMap(cu, cv, cw)
        self.image_shape = base.image_shape

    def project(self, points_mm):
        return self._rational.evaluate(points_mm)

    def as_rational(self):
        return self._rational

    def to_dict(self):
        return {"model": "test-cubic"}


def experiment_cameras(n_views=5):
    """About 7 px/mm at 600 mm, 640x400 px: voxels (0.125 mm) project smaller than a pixel."""
    cams = []
    for theta in np.radians(np.linspace(-60, 60, n_views)):
        cams.append(
            PinholeCamera.look_at(
                (600 * np.sin(theta), 0, 600 * np.cos(theta)),
                (0, 0, 0),
                focal_length_mm=84.0,
                pixel_pitch_mm=0.02,
                image_shape=(400, 640),
            )
        )
    return cams


def dot_product_mismatch(projector, rng):
    x = rng.random(projector.grid.shape, dtype=np.float32)
    y = [rng.random(shape, dtype=np.float32) for shape in map(tuple, projector.shapes)]
    ax = projector.forward(x)
    aty = projector.back(y)
    lhs = sum(float(np.dot(a.ravel().astype(np.float64), b.ravel())) for a, b in zip(ax, y, strict=True))
    rhs = float(np.dot(x.ravel().astype(np.float64), aty.ravel()))
    return abs(lhs - rhs) / abs(lhs)


@pytest.mark.parametrize("cameras", ["thesis", "experiment", "cubic", "cropped"])
def test_forward_and_back_are_adjoint_on_64_cubed(cameras):
    """Also with images that cut through the volume (footprints crossing the image border)."""
    cams = {
        "thesis": lambda: arc_cameras(5),
        "experiment": experiment_cameras,
        "cubic": lambda: [CubicCamera(c) for c in arc_cameras(3)],
        "cropped": lambda: arc_cameras(3, image_shape=(61, 83)) + experiment_cameras(2)[:1],
    }[cameras]()
    projector = Projector(cams, GRID64)
    assert dot_product_mismatch(projector, np.random.default_rng(1)) < 1e-5


def test_footprint_rule_follows_projected_voxel_size():
    thesis = Projector(arc_cameras(3), GRID64)
    # 0.125 mm at 12 px/mm = 1.5 px: the box covers the whole shadow
    assert thesis.half_widths_px[1] == pytest.approx([0.75, 0.75], rel=0.01)
    experiment = Projector(experiment_cameras(3), GRID64)
    assert experiment.half_widths_px == pytest.approx(np.full((3, 2), 0.4375), rel=0.01)  # 0.875 px


def test_single_voxel_weights_sum_to_its_projected_area_and_centre_on_its_projection():
    cams = [CubicCamera(c) for c in arc_cameras(3)] + experiment_cameras(2)
    projector = Projector(cams, GRID64)
    vol = GRID64.zeros()
    j = (20, 37, 45)
    vol[j] = 1.0
    centre = np.array([[GRID64.axis_mm(k)[j[k]] for k in range(3)]])
    for cam, img in zip(cams, projector.forward(vol), strict=True):
        area = footprint(cam, GRID64, centre)[0, 3]
        assert img.sum() == pytest.approx(area, rel=1e-4)
        assert img.max() <= area  # (<= 1 when a_j <= 1 px^2; a pixel inside a large shadow: chord / h)
        rows, cols = np.indices(img.shape)
        centroid = np.array([(cols * img).sum(), (rows * img).sum()]) / img.sum()
        # a pixel-integrated footprint that is not a whole number of pixels wide moves it < 0.1 px
        assert np.abs(centroid - cam.project(centre)[0]).max() < 0.1
    # the projected area in px^2: (voxel size x magnification)^2, 1.5^2 for the thesis's cameras
    assert footprint(cams[1], GRID64, centre)[0, 3] == pytest.approx(2.25, rel=0.02)


def test_weights_and_fractions_are_bounded():
    """``w_ij <= a_j`` (<= 1 for voxels of at most a pixel) and the MART fractions ``w_ij / a_j <= 1``."""
    grid = Grid((-1, 1), (-1, 1), (-1, 1), voxels_per_mm=8)
    projector = Projector(experiment_cameras(3), grid)
    for v in range(3):
        w = projector.matrix(v)
        f = projector.matrix(v, fractions=True)
        assert 0 < w.data.max() <= 0.8  # 0.875 px voxels: a_j = 0.77 px^2
        assert f.data.max() <= 1.0 + 1e-4  # (interpolation of the footprint along a column: 1e-5)
        assert np.asarray(f.sum(axis=0)).ravel() == pytest.approx(1.0, abs=1e-5)


def test_uniform_slab_at_theta_zero_has_no_holes_or_aliasing():
    """A one-voxel-thick uniform slab seen face-on projects to a uniform image (voxel = 1.5 px)."""
    grid = Grid((-4, 4), (-4, 4), (0, 0.125), voxels_per_mm=8)
    projector = Projector(arc_cameras(1, arc_deg=0.0), grid)
    slab = np.ones(grid.shape, dtype=np.float32)
    interior = projector.forward(slab)[0][160:240, 160:240]
    assert interior.std() / interior.mean() < 1e-3


def test_matrix_is_the_same_operator():
    grid = Grid((-2, 2), (-1, 1), (-1, 1), voxels_per_mm=8)
    cams = arc_cameras(2, image_shape=(30, 41))  # the grid overflows the images
    projector = Projector(cams, grid)
    x = np.random.default_rng(2).random(grid.shape, dtype=np.float32)
    for v, img in enumerate(projector.forward(x)):
        assert projector.matrix(v) @ x.ravel() == pytest.approx(img.ravel(), rel=1e-5, abs=1e-6)


def test_voxels_outside_an_image_contribute_nothing_and_receive_nothing():
    # a 60x80 px image around the origin sees only the middle of a 64^3 (8 mm) grid
    cams = arc_cameras(1, arc_deg=0.0, image_shape=(60, 80))
    projector = Projector(cams, GRID64)
    vol = GRID64.zeros()
    vol[0, 32, 32] = 1.0  # x = -4 mm projects to u = 40 - 48 < 0
    assert not projector.forward(vol)[0].any()
    back = projector.back([np.ones((60, 80), np.float32)])
    assert back[0, 32, 32] == 0 and back[32, 32, 32] > 0


def test_masked_pixels_do_not_back_project():
    cams = arc_cameras(1, arc_deg=0.0, image_shape=(60, 80))
    mask = np.ones((60, 80), bool)
    mask[:, :40] = False
    projector = Projector(cams, GRID64, mask=[mask])
    back = projector.back([np.ones((60, 80), np.float32)])
    assert back[:30].max() == 0  # x < 0 projects to u < 40
    assert back[34:40, 32, 32].min() > 0


def test_camera_that_sees_none_of_the_volume_is_refused():
    away = PinholeCamera.look_at(
        (0, 0, 1000), (0, 0, 2000), focal_length_mm=30, pixel_pitch_mm=0.0025, image_shape=(400, 400)
    )
    aside = PinholeCamera.look_at(
        (0, 0, 1000), (300, 0, 0), focal_length_mm=30, pixel_pitch_mm=0.0025, image_shape=(400, 400)
    )
    for cam in (away, aside):
        for _ in range(2):  # the second time from the checks kept for the camera
            with pytest.raises(ReconstructionError, match="camera 1 sees none of the volume"):
                Projector([arc_cameras(1)[0], cam], GRID64)


def test_part_of_the_volume_behind_a_camera_is_warned_about(caplog):
    inside = PinholeCamera.look_at(
        (0, 0, 2), (0, 0, 1000), focal_length_mm=5, pixel_pitch_mm=0.01, image_shape=(400, 400)
    )  # in the grid, looking away from most of it
    for _ in range(2):  # warned again by a second projector, whose checks are the kept ones
        caplog.clear()
        with caplog.at_level("WARNING", logger="reconstruction.projectors.matrix_free"):
            Projector([arc_cameras(1)[0], inside], GRID64)
        warned = [r.getMessage() for r in caplog.records]
        assert warned[0].startswith("camera 1 (PinholeCamera): its denominator is <= 0")
        assert all(w.startswith("camera 1") for w in warned)  # and voxels 2 mm from it project > 62 px
    caplog.clear()
    with caplog.at_level("WARNING", logger="reconstruction.projectors.matrix_free"):
        Projector(arc_cameras(3), GRID64)
    assert not caplog.records


def test_bad_projector_inputs():
    cams = arc_cameras(2)
    with pytest.raises(ReconstructionError, match="cameras is empty"):
        Projector([], GRID64)
    with pytest.raises(ReconstructionError, match="no as_rational"):
        Projector([object()], GRID64)
    with pytest.raises(ReconstructionError, match="mask has 1 images for 2 cameras"):
        Projector(cams, GRID64, mask=[np.ones((400, 400), bool)])
    projector = Projector(cams, GRID64)
    with pytest.raises(ReconstructionError, match=r"images\[1\] has shape \(400, 401\)"):
        projector.back([np.zeros((400, 400)), np.zeros((400, 401))])
    with pytest.raises(ReconstructionError, match="the grid needs"):
        projector.forward(np.zeros((64, 64, 63), np.float32))
