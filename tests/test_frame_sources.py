"""Frame sources of the simulated camera: phase interpolation, intensifier noise, quantisation."""

from __future__ import annotations

import numpy as np
import pytest

from sim.frame_sources import IntensifierNoise, PhaseImageSource


def _phase_images(n=48, shape=(4, 5)):
    phases = 2 * np.pi * np.arange(n) / n
    return 1000 + 500 * np.cos(phases)[:, None, None] * np.ones(shape)


def test_phase_interpolation_follows_the_forcing():
    source = PhaseImageSource(_phase_images(), freq_hz=955.0)
    t = np.linspace(0, 3e-3, 37)
    frames = source(t)
    assert frames.shape == (37, 4, 5) and frames.dtype == np.uint16
    expected = 1000 + 500 * np.cos(2 * np.pi * 955.0 * t)
    assert (
        np.max(np.abs(frames[:, 0, 0] - expected)) < 500 * (1 - np.cos(np.pi / 48)) + 1
    )  # chord error + rounding


def test_custom_phase_function():
    source = PhaseImageSource(_phase_images(), phase_of_time=lambda t: np.full_like(t, np.pi))
    assert source(np.zeros(3))[:, 2, 2].tolist() == [500, 500, 500]


def test_intensifier_noise_statistics_and_12bit_clip():
    noise = IntensifierNoise(counts_per_photoelectron=4.0, dark_counts=40.0, read_noise_counts=3.0)
    rng = np.random.default_rng(0)
    counts = noise.apply(np.full((200, 50, 50), 400.0), rng).astype(float)
    assert counts.mean() == pytest.approx(440.0, abs=1.0)
    assert counts.var() == pytest.approx(
        4.0 * 400.0 + 9.0 + 1 / 12, rel=0.05
    )  # gain x signal + read + rounding
    assert noise.apply(np.full((2, 2), 1e6), rng).max() == 4095
