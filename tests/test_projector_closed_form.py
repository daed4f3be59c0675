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
