"""Shared simulated camera with every defect, its calibration stacks and a defect-free image."""

from __future__ import annotations

from functools import cache

import numpy as np

from reconstruction.preprocess import CorrectionInputs, fit_response
from sim.camera_defects import CameraDefects

SHAPE = (96, 128)
FULL_SCALE = 4095
LEVELS_COUNTS = np.array([300.0, 800.0, 1400.0, 2000.0, 2700.0, 3400.0, 4000.0])
"""Flat light levels, defect-free counts (the top one saturates the brightest pixels)."""


def flame_image(shape: tuple[int, int] = SHAPE, peak: float = 3000.0) -> np.ndarray:
    """A smooth defect-free test image: two flame branches on a dim base."""
    v, u = np.mgrid[0 : shape[0], 0 : shape[1]].astype(float)
    rows, cols = shape
    branch = np.exp(-(((u - 0.35 * cols) / (0.08 * cols)) ** 2)) + np.exp(
        -(((u - 0.65 * cols) / (0.08 * cols)) ** 2)
    )
    return peak * branch * np.exp(-(((v - 0.5 * rows) / (0.3 * rows)) ** 2)) + 20.0


@cache
def camera() -> CameraDefects:
    return CameraDefects(SHAPE, seed=7)


@cache
def calibration_means() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(dark mean, background mean, dark-subtracted flat means (K, ...), flat validity (K, ...))."""
    cam = camera()
    dark = cam.dark_stack(64).mean(axis=0)
    background = cam.background_stack(64).mean(axis=0)
    raw_flats = np.stack([s.mean(axis=0) for s in cam.flat_stacks(LEVELS_COUNTS, 16)])
    return dark, background, raw_flats - dark, raw_flats < 0.97 * FULL_SCALE


@cache
def inputs() -> CorrectionInputs:
    dark, background, flats, valid = calibration_means()
    response = fit_response(flats, LEVELS_COUNTS / LEVELS_COUNTS.max(), valid=valid)
    return CorrectionInputs(dark=dark, background=background, response=response, sources={"test": "sim"})


def rms_fraction(image: np.ndarray, truth: np.ndarray) -> float:
    """RMS difference as a fraction of the truth's maximum."""
    return float(np.sqrt(np.mean((np.asarray(image, float) - truth) ** 2)) / truth.max())
