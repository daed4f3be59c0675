"""The reference phantom: a hollow, thresholded, axisymmetric conical sheet, movable and tiltable."""

import numpy as np
import pytest
from recon_setup import THESIS_GRID

from reconstruction import ConicalSheetPhantom, Grid, ReconstructionError, reference_phantom


@pytest.fixture(scope="module")
def phantom():
    return reference_phantom(THESIS_GRID)


def test_thresholded_at_20_percent_and_zero_near_the_axis(phantom):
    nonzero = phantom[phantom > 0]
    assert nonzero.min() >= 0.2 * phantom.max()
    x, _, z = THESIS_GRID.centres_mm()
    assert not phantom[np.hypot(x, z) < 1.0].any()  # hollow core, well inside the 1.5 mm root radius
    assert 0.05 < (phantom > 0).mean() < 0.3


def test_axisymmetric_about_y(phantom):
    # a quarter turn about Y maps the grid onto itself: (x, z) -> (z, -x)
    turned = np.flip(np.transpose(phantom, (2, 1, 0)), axis=2)
    assert np.abs(turned - phantom).max() < 1e-6


def test_sheet_radius_follows_the_cone():
    p = ConicalSheetPhantom()
    s = np.linspace(2.0, 10.0, 5)
    for si in s:
        r = np.linspace(0, 6, 601)
        pts = np.stack([r, np.full_like(r, p.base_mm[1] + si), np.zeros_like(r)], axis=1)
        peak_r = r[np.argmax(p.evaluate(pts))]
        assert peak_r == pytest.approx(p.base_radius_mm + si * np.tan(np.radians(p.half_angle_deg)), abs=0.02)


def test_axial_envelope_peaks_half_way_and_vanishes_outside():
    p = ConicalSheetPhantom()
    s = np.linspace(-1, p.length_mm + 1, 141)
    r = p.base_radius_mm + np.clip(s, 0, None) * np.tan(np.radians(p.half_angle_deg))
    values = p.evaluate(np.stack([r, p.base_mm[1] + s, np.zeros_like(s)], axis=1))
    assert s[np.argmax(values)] == pytest.approx(p.length_mm / 2, abs=0.1)
    assert not values[(s < 0) | (s > p.length_mm)].any()


def test_moved_and_tilted_axis():
    grid = Grid((-8, 8), (-7, 7), (-8, 8), voxels_per_mm=4)
    tilt = np.radians(10)
    p = ConicalSheetPhantom(base_mm=(1.0, -6.0, -2.0), axis=(np.sin(tilt), np.cos(tilt), 0.0))
    vol = p.sample(grid)
    x, y, z = grid.centres_mm()
    weights = vol / vol.sum()
    centroid = np.array([(x * weights).sum(), (y * weights).sum(), (z * weights).sum()])
    s = centroid[1] - p.base_mm[1]
    # the centroid of a hollow axisymmetric sheet lies on its axis
    assert centroid[0] == pytest.approx(1.0 + s * np.tan(tilt), abs=0.1)
    assert centroid[2] == pytest.approx(-2.0, abs=0.05)


def test_scaled_phantom_is_the_same_shape():
    small = ConicalSheetPhantom().scaled(0.5)
    assert small.length_mm == 6.0 and small.base_mm == (0.0, -3.0, 0.0)
    pts = np.array([[1.2, 1.0, 0.3], [2.0, -2.0, 1.0]])
    assert small.evaluate(pts * 0.5) == pytest.approx(ConicalSheetPhantom().evaluate(pts))


def test_bad_parameters_and_a_grid_that_misses_the_phantom():
    with pytest.raises(ReconstructionError, match="thickness_mm"):
        ConicalSheetPhantom(thickness_mm=0)
    with pytest.raises(ReconstructionError, match="does not intersect"):
        ConicalSheetPhantom().sample(Grid((30, 31), (0, 1), (0, 1)))
