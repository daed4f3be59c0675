"""Q, Gaussian smoothing and scaling of final volumes."""

import numpy as np
import pytest

from reconstruction import ReconstructionError, quality, scale_to_max, smooth


def test_quality_is_one_for_a_scaled_copy_and_lower_otherwise():
    rng = np.random.default_rng(0)
    truth = rng.random((8, 9, 10)).astype(np.float32)
    assert quality(3.0 * truth, truth) == pytest.approx(1.0)
    noisy = truth + rng.normal(0, 0.3, truth.shape)
    expected = np.sum(noisy * truth) / np.sqrt(np.sum(noisy**2) * np.sum(truth**2))
    assert quality(noisy, truth) == pytest.approx(expected) and quality(noisy, truth) < 0.99


def test_quality_errors():
    with pytest.raises(ReconstructionError, match="differs from truth"):
        quality(np.ones((2, 2, 2)), np.ones((2, 2, 3)))
    with pytest.raises(ReconstructionError, match="all zero"):
        quality(np.zeros((2, 2, 2)), np.ones((2, 2, 2)))


def test_smooth_keeps_the_sum_and_spreads_a_point():
    vol = np.zeros((21, 21, 21), np.float32)
    vol[10, 10, 10] = 1.0
    out = smooth(vol, sigma_voxels=2.0)
    assert out.dtype == np.float32 and out.sum() == pytest.approx(1.0, rel=1e-3)
    profile = out[:, 10, 10] / out[10, 10, 10]
    assert profile[12] == pytest.approx(np.exp(-0.5), rel=0.02)
    assert smooth(vol, 0) is not vol and np.array_equal(smooth(vol, 0), vol)
    with pytest.raises(ReconstructionError, match="sigma_voxels"):
        smooth(vol, -1)


def test_scale_to_max():
    vol = np.array([[[0.5, 2.0]]], np.float32)
    assert scale_to_max(vol, 100.0).max() == pytest.approx(100.0)
    with pytest.raises(ReconstructionError, match="maximum"):
        scale_to_max(np.zeros((2, 2, 2)))
