"""The thesis's axisymmetric phantom from a side image (inverse Abel, threshold, sweep about Y)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ctc.studies.abel_phantom import (
    FORWARD_CHECK_TOLERANCE,
    CrossSection,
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
    assert forward_check(section) < FORWARD_CHECK_TOLERANCE  # the three-point inversion passes
    for error in (1.01, 0.99):  # and the same inversion 1 % off does not
        assert forward_check(replace(section, inverse=error * section.inverse)) > FORWARD_CHECK_TOLERANCE


def _ring_section(scale: float = 1.0, radius_stretch: float = 1.0) -> CrossSection:
    """A known ring profile f(r, y) and its side image by direct integration along the line of sight."""
    r = np.arange(81) / 10.0
    y = np.linspace(0.0, 4.0, 5)
    ring_mm = 3.0 + 0.5 * y[:, None]

    def profile(radius):
        return np.exp(-(((radius - ring_mm) / 0.7) ** 2)) * (1.0 + 0.2 * y[:, None])

    z = np.linspace(-8.0, 8.0, 32001)
    rr = np.hypot(r[:, None], z[None, :])  # (x, z)
    image = np.stack([np.trapezoid(np.where(rr <= 8.0, np.exp(-(((rr - ring_mm[k]) / 0.7) ** 2)), 0.0), z, axis=1)
                      * (1.0 + 0.2 * y[k]) for k in range(y.size)])  # fmt: skip
    inverse = scale * profile(r[None, :] * radius_stretch)
    return CrossSection(inverse, r, y, image, inverse)


def test_forward_check_passes_an_exact_inversion_and_flags_a_one_percent_error():
    assert forward_check(_ring_section()) < 0.3 * FORWARD_CHECK_TOLERANCE  # linear in r between radii: 0.1 %
    assert forward_check(_ring_section(scale=1.01)) > FORWARD_CHECK_TOLERANCE
    assert forward_check(_ring_section(scale=0.99)) > FORWARD_CHECK_TOLERANCE
    assert forward_check(_ring_section(radius_stretch=1.01)) > FORWARD_CHECK_TOLERANCE


def test_forward_check_has_no_mask_edge(section):
    """No pixel enters or leaves the comparison as the image changes: the check moves by at most the
    size of the change (a masked comparison jumps when pixels cross its threshold)."""
    base = forward_check(section)
    norm = np.linalg.norm(section.half_image)
    rng = np.random.default_rng(1)
    for _ in range(5):
        delta = 1e-3 * section.half_image.max() * rng.standard_normal(section.half_image.shape)
        moved = forward_check(replace(section, half_image=section.half_image + delta))
        assert abs(moved - base) <= 1.05 * np.linalg.norm(delta) / norm


def test_symmetrised_half_keeps_every_radius():
    for cols in (81, 141, 161, 231):  # centroids that land just below a whole column included
        image, _ = synthetic_side_image((100, cols))
        assert symmetrised_half(image - image.min()).shape == (100, (cols + 1) // 2)
    image, base_row = synthetic_side_image()
    assert cross_section(image, px_per_mm=10.0, base_row=base_row).r_mm.size == (image.shape[1] + 1) // 2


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
