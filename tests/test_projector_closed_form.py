"""The projector's closed form (footprints at most 2 px wide: 3 pixels per axis) against its general
loop over the pixels a footprint touches: the same weights, also where the image cuts the footprints.

An image of fewer than 3 rows cannot hold the closed form's 3 rows, so the kernels take the general
loop there; with the same principal point its 2 rows are the top rows of a taller image's pixels.
"""

import numpy as np

from reconstruction import Grid, PinholeCamera, Projector


def camera(rows: int, theta_deg: float) -> PinholeCamera:
    """The experiment's optics (0.875 px voxels); the grid's centre projects onto row 0.5."""
    t = np.radians(theta_deg)
    return PinholeCamera.look_at(
        (600 * np.sin(t), 0, 600 * np.cos(t)),
        (0, 0, 0),
        focal_length_mm=84.0,
        pixel_pitch_mm=0.02,
        image_shape=(rows, 41),
        principal_point_px=(20.0, 0.5),
    )


def test_closed_form_weights_equal_the_general_loop_s_across_the_image_edges():
    grid = Grid((-1.5, 1.5), (-1, 1), (-1.5, 1.5), voxels_per_mm=8)  # 18 px wide: cut by the columns too
    for theta in (0.0, 35.0, 60.0):
        closed = Projector([camera(30, theta)], grid).matrix(0).toarray()[: 2 * 41]
        general = Projector([camera(2, theta)], grid).matrix(0).toarray()
        assert general.sum() > 0.2 * closed.sum() > 0  # the 2 rows hold a good part of the light
        np.testing.assert_allclose(closed, general, rtol=0, atol=1e-6)


def test_a_view_whose_pixels_are_all_valid_normalises_as_one_read_from_its_valid_image():
    """The normalising sums of a fully valid view come from the overlaps alone; one invalid pixel in a
    corner no voxel reaches makes the kernels read the valid image instead: the same MFG, SMART and SART
    updates, in the closed form (30 rows) and in the general loop (2 rows)."""
    from reconstruction.projectors import kernels as K

    grid = Grid((-1.5, 1.5), (-1, 1), (-1.5, 1.5), voxels_per_mm=8)
    rng = np.random.default_rng(3)
    for rows in (30, 2):
        projector = Projector([camera(rows, 0.0), camera(rows, 35.0)], grid)
        stack = rng.uniform(0.5, 1.5, (2, rows, 41)).astype(np.float32)
        start = rng.uniform(0.5, 1.5, grid.shape).astype(np.float32)
        read = projector.valid.copy()
        read[:, -1, -1] = 0  # outside every footprint: only the way the sums are formed changes
        assert projector.valid.all() and not projector.matrix(0).toarray()[(rows - 1) * 41 + 40].any()
        np.testing.assert_allclose(
            projector.gather(grid.zeros(), stack, K.MFG),
            projector.gather(grid.zeros(), stack, K.MFG, valid=read),
            rtol=1e-6,
        )
        for mode in (K.SMART, K.ADDITIVE):
            full, partial = start.copy(), start.copy()
            projector.gather(full, stack - 1.0, mode, 0.5)
            projector.gather(partial, stack - 1.0, mode, 0.5, valid=read)
            assert not np.array_equal(full, start)
            np.testing.assert_allclose(full, partial, rtol=1e-5)
