"""Grid: voxel centres, shape, spacing, volumes, and errors for empty or malformed grids."""

import numpy as np
import pytest

from reconstruction import Grid, ReconstructionError
from reconstruction.errors import CtcError


def test_thesis_phantom_grid_shape_and_centres():
    g = Grid(x_mm=(-6, 6), y_mm=(-7, 7), z_mm=(-6, 6), voxels_per_mm=8)
    assert g.shape == (96, 112, 96)
    assert g.size == 96 * 112 * 96
    assert g.spacing_mm == 0.125
    x = g.axis_mm(0)
    assert x[0] == pytest.approx(-6 + 0.0625) and x[-1] == pytest.approx(6 - 0.0625)
    assert np.allclose(np.diff(g.axis_mm(1)), 0.125)
    xs, ys, zs = g.centres_mm()
    assert xs.shape == g.shape and ys[0, 5, 0] == pytest.approx(-7 + 5.5 * 0.125)
    assert zs[0, 0, -1] == pytest.approx(6 - 0.0625)


def test_experiment_grid_is_41_million_voxels():
    g = Grid(x_mm=(-20, 20), y_mm=(0, 50), z_mm=(-20, 20))
    assert g.shape == (320, 400, 320)
    corners = g.corners_mm()
    assert corners.min(axis=0) == pytest.approx([-20, 0, -20])
    assert corners.max(axis=0) == pytest.approx([20, 50, 20])


def test_zeros_is_float32_indexed_ix_iy_iz():
    g = Grid((0, 1), (0, 2), (0, 3), voxels_per_mm=4)
    vol = g.zeros()
    assert vol.dtype == np.float32 and vol.shape == (4, 8, 12) and not vol.any()


def test_non_integer_extent_is_rounded_and_centred():
    g = Grid((0, 1.01), (0, 1), (0, 1), voxels_per_mm=10)
    assert g.shape[0] == 10
    assert g.axis_mm(0).mean() == pytest.approx(0.505)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(x_mm=(1, 1), y_mm=(0, 1), z_mm=(0, 1)), "x_mm"),
        (dict(x_mm=(0, 1), y_mm=(2, 1), z_mm=(0, 1)), "y_mm"),
        (dict(x_mm=(0, 1), y_mm=(0, 1), z_mm=(0, 0.01)), "holds no voxel"),
        (dict(x_mm=(0, 1), y_mm=(0, 1), z_mm=(0, 1), voxels_per_mm=0), "voxels_per_mm"),
        (dict(x_mm=(0, np.nan), y_mm=(0, 1), z_mm=(0, 1)), "x_mm"),
        (dict(x_mm="ab", y_mm=(0, 1), z_mm=(0, 1)), "pair"),
    ],
)
def test_empty_or_malformed_grid_is_refused(kwargs, fragment):
    with pytest.raises(ReconstructionError, match=fragment) as err:
        Grid(**kwargs)
    assert isinstance(err.value, CtcError)


def test_check_volume_names_the_expected_shape():
    g = Grid((0, 1), (0, 1), (0, 1), voxels_per_mm=4)
    with pytest.raises(ReconstructionError, match=r"\(4, 4, 4\)"):
        g.check_volume(np.zeros((4, 4, 5)))
