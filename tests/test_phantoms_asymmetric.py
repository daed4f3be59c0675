"""Asymmetric phantoms and the Abel phantom on a grid: symmetry, threshold, interpolation, forward checks."""

from __future__ import annotations

import numpy as np
import pytest

from ctc.studies.abel_phantom import (
    FORWARD_CHECK_TOLERANCE,
    abel_phantom,
    forward_check,
    render_check,
    synthetic_side_image,
)
from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid
from reconstruction.phantoms import ConicalSheetPhantom
from reconstruction.phantoms_asymmetric import MultiLobeFlame, OneSidedFlame, TiltedFlame

GRID = Grid((-6, 6), (-7, 7), (-6, 6), voxels_per_mm=4)


def _rotate_y(points: np.ndarray, angle_deg: float) -> np.ndarray:
    """Points turned about +Y by ``angle_deg`` (from +X towards +Z)."""
    t = np.radians(angle_deg)
    c, s = np.cos(t), np.sin(t)
    x, y, z = points.T
    return np.stack([c * x - s * z, y, s * x + c * z], axis=1)


def _centroid(volume: np.ndarray, grid: Grid) -> np.ndarray:
    x, y, z = grid.centres_mm()
    return np.array([(a * volume).sum() / volume.sum() for a in (x, y, z)])


@pytest.mark.parametrize("phantom", [TiltedFlame(), OneSidedFlame(), MultiLobeFlame()], ids=type)
def test_threshold_axis_clear_and_not_axisymmetric(phantom):
    volume = phantom.sample(GRID)
    assert volume.dtype == np.float32 and volume.shape == GRID.shape
    nonzero = volume[volume > 0]
    assert nonzero.min() >= 0.2 * volume.max() - 1e-6  # thresholded at 20 % of the maximum
    assert not phantom.axisymmetric
    assert not np.allclose(volume, volume[::-1, :, :], atol=0.05 * volume.max())


def test_tilted_flame_leans_and_moves():
    straight = TiltedFlame(tilt_deg=0.0, offset_x_mm=0.0, offset_z_mm=0.0)
    np.testing.assert_allclose(straight.sample(GRID), ConicalSheetPhantom().sample(GRID), atol=1e-6)
    moved = TiltedFlame(tilt_deg=0.0, offset_x_mm=1.0, offset_z_mm=-0.5).sample(GRID)
    np.testing.assert_allclose(_centroid(moved, GRID)[[0, 2]], [1.0, -0.5], atol=0.05)
    tilted = TiltedFlame(tilt_deg=15.0, tilt_azimuth_deg=0.0, offset_x_mm=0.0, offset_z_mm=0.0).sample(GRID)
    y = GRID.axis_mm(1)
    band = tilted[:, (y > -1.0) & (y < 1.0), :]  # 5..7 mm up the axis: its centre 1.3..1.9 mm along +X
    assert 1.1 < _centroid_of(band, GRID)[0] < 2.1
    assert abs(_centroid_of(band, GRID)[1]) < 0.1
    with pytest.raises(ReconstructionError, match="tilt_deg"):
        TiltedFlame(tilt_deg=70.0)


def _centroid_of(part: np.ndarray, grid: Grid) -> np.ndarray:
    x = grid.axis_mm(0)[:, None, None]
    z = grid.axis_mm(2)[None, None, :]
    return np.array([(x * part).sum() / part.sum(), (z * part).sum() / part.sum()])


def test_one_sided_flame_is_brighter_on_its_side_and_mirror_symmetric():
    flame = OneSidedFlame(amplitude=0.8, azimuth_deg=0.0)
    volume = flame.sample(GRID)
    plus_x = volume[GRID.axis_mm(0) > 0].sum()
    minus_x = volume[GRID.axis_mm(0) < 0].sum()
    assert plus_x > 1.5 * minus_x
    np.testing.assert_allclose(volume, volume[:, :, ::-1], atol=1e-6)  # symmetric about the XY plane
    assert OneSidedFlame(amplitude=0.0).axisymmetric
    np.testing.assert_allclose(OneSidedFlame(amplitude=0.0).sample(GRID), ConicalSheetPhantom().sample(GRID))
    with pytest.raises(ReconstructionError, match="amplitude"):
        OneSidedFlame(amplitude=1.5)


def test_multi_lobe_flame_has_its_rotational_symmetry():
    flame = MultiLobeFlame(lobes=3, lobe_amplitude_mm=1.2)
    rng = np.random.default_rng(1)
    points = rng.uniform([-6, -6, -6], [6, 6, 6], (4000, 3))
    values = flame.evaluate(points)
    np.testing.assert_allclose(flame.evaluate(_rotate_y(points, 120.0)), values, atol=1e-9)
    assert np.abs(flame.evaluate(_rotate_y(points, 60.0)) - values).max() > 0.3
    assert MultiLobeFlame(lobe_amplitude_mm=0.0).axisymmetric


@pytest.fixture(scope="module")
def abel():
    image, base_row = synthetic_side_image(
        (140, 141), 10.0, base_radius_mm=1.5, half_angle_deg=17.0, sheet_mm=0.6, height_mm=12.0
    )
    volume, section = abel_phantom(GRID, image, px_per_mm=10.0, base_row=base_row, base_y_mm=-6.0)
    return image, base_row, volume, section


def test_abel_phantom_on_a_grid_is_axisymmetric_thresholded_and_placed(abel):
    image, base_row, volume, section = abel
    np.testing.assert_allclose(volume, volume[::-1, :, :], atol=1e-6)
    np.testing.assert_allclose(volume, volume[:, :, ::-1], atol=1e-6)
    np.testing.assert_allclose(volume, volume.transpose(2, 1, 0), atol=1e-4 * volume.max())
    assert section.values[section.values > 0].min() >= 0.2 * section.values.max()
    # nothing below the base (Y = -6 mm), nothing on the axis
    assert not volume[:, GRID.axis_mm(1) < -6.2, :].any()
    axis = np.hypot(*np.meshgrid(GRID.axis_mm(0), GRID.axis_mm(2), indexing="ij")) < 0.5
    assert not volume.transpose(0, 2, 1)[axis].any()
    # linear interpolation: a voxel half way between two image rows takes the mean of the rows
    y_rows = section.y_mm
    r = float(section.r_mm[np.argmax(section.values.max(axis=0))])
    row = int(np.argmax(section.values.max(axis=1)))
    mid_y = 0.5 * (y_rows[row] + y_rows[row + 1])
    grid1 = Grid((r - 0.05, r + 0.05), (mid_y - 0.05, mid_y + 0.05), (-0.05, 0.05), voxels_per_mm=10)
    k = int(np.argmin(np.abs(section.r_mm - r)))
    one, _ = abel_phantom(grid1, image, px_per_mm=10.0, base_row=base_row, base_y_mm=-6.0)
    assert one[0, 0, 0] == pytest.approx(
        0.5 * (section.values[row, k] + section.values[row + 1, k]), rel=1e-5
    )


@pytest.mark.integration  # renders a large side image (the line-integral kernels compile cold)
def test_abel_phantom_forward_projections_match_the_side_image(abel):
    image, base_row, volume, section = abel
    assert forward_check(section) < FORWARD_CHECK_TOLERANCE  # exact forward Abel transform (0.0038)
    assert render_check(volume, GRID, image, px_per_mm=10.0, base_row=base_row, base_y_mm=-6.0) < 0.08  # ours
    # and the check can fail: a flame placed 1 mm too high does not match
    high, _ = abel_phantom(GRID, image, px_per_mm=10.0, base_row=base_row, base_y_mm=-5.0)
    assert render_check(high, GRID, image, px_per_mm=10.0, base_row=base_row, base_y_mm=-6.0) > 0.15


def test_abel_phantom_refuses_a_flame_outside_the_grid(abel):
    image, base_row, _, _ = abel
    with pytest.raises(ReconstructionError, match="does not intersect"):
        abel_phantom(GRID, image, px_per_mm=10.0, base_row=base_row, base_y_mm=30.0)
    with pytest.raises(ReconstructionError, match="base_row"):
        abel_phantom(GRID, image, px_per_mm=10.0)
