"""The thesis's axisymmetric phantom from a side image (inverse Abel, threshold, sweep about Y)."""

from __future__ import annotations

import numpy as np
import pytest

from reconstruction.abel_phantom import (
    cross_section,
    forward_check,
    grey,
    sweep_about_y,
    symmetrised_half,
    synthetic_side_image,
)
from reconstruction.errors import ReconstructionInputError


@pytest.fixture(scope="module")
def section():
    image, base_row = synthetic_side_image()
    return cross_section(image, px_per_mm=10.0, base_row=base_row)


def test_threshold_and_axis_zero(section):
    values = section.values
    peak = values.max()
    nonzero = values[values > 0]
    assert nonzero.min() >= 0.2 * peak  # nothing between 0 and 20 % of the maximum
    assert np.all(values[:, section.r_mm < 0.5] == 0.0)
    # the hollow cone: the brightest radius grows with height
    rows_with_flame = [i for i in range(values.shape[0]) if values[i].max() > 0.5 * peak]
    low, high = max(rows_with_flame), min(rows_with_flame)
    assert section.r_mm[values[high].argmax()] > section.r_mm[values[low].argmax()]


def test_forward_projection_reproduces_the_image(section):
    assert forward_check(section) < 0.12
    image, base_row = synthetic_side_image()
    raw = cross_section(image, px_per_mm=10.0, base_row=base_row, threshold=0.0, axis_zero_mm=0.0)
    assert forward_check(raw) < 0.07


def test_sweep_is_axisymmetric_and_interpolates_linearly(section):
    x = z = np.arange(-6.0, 6.0, 0.125) + 0.0625
    y = section.y_mm[::-1][20:60]
    volume = sweep_about_y(section, x, y, z)
    assert volume.dtype == np.float32 and volume.shape == (x.size, y.size, z.size)
    np.testing.assert_array_equal(volume, volume[::-1, :, :])
    np.testing.assert_array_equal(volume, volume[:, :, ::-1])
    np.testing.assert_allclose(volume, volume.transpose(2, 1, 0), atol=1e-5)
    # a voxel on a pixel row, at a column's radius, takes that pixel's value
    row = np.flatnonzero(section.y_mm == y[10])[0]
    k = int(np.argmax(section.values[row]))
    r = section.r_mm[k]
    on_pixel = sweep_about_y(section, np.array([r]), np.array([y[10]]), np.array([0.0]))[0, 0, 0]
    assert on_pixel == pytest.approx(section.values[row, k], rel=1e-6)
    # halfway between two rows: the mean of the two
    y_mid = 0.5 * (section.y_mm[row] + section.y_mm[row - 1])
    mid = sweep_about_y(section, np.array([r]), np.array([y_mid]), np.array([0.0]))[0, 0, 0]
    assert mid == pytest.approx(0.5 * (section.values[row, k] + section.values[row - 1, k]), rel=1e-6)
    # an off-centre axis moves the flame
    shifted = sweep_about_y(section, x, y, z, axis_x_mm=1.0)
    assert not np.allclose(shifted, volume)


def test_grey_and_halves():
    rgb = np.zeros((4, 5, 3))
    rgb[..., 1] = 100.0
    assert grey(rgb)[0, 0] == pytest.approx(58.7)
    image = np.array([[1.0, 2.0, 5.0, 2.0, 1.0]])
    np.testing.assert_allclose(symmetrised_half(image), [[5.0, 2.0, 1.0]])
    with pytest.raises(ReconstructionInputError, match="blank"):
        symmetrised_half(np.zeros((3, 3)))
    with pytest.raises(ReconstructionInputError, match="px_per_mm"):
        cross_section(image, px_per_mm=0, base_row=0)
    with pytest.raises(ReconstructionInputError, match="side image must be"):
        grey(np.zeros((2, 2, 2, 2)))
