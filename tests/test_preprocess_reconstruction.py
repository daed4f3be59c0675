"""Acceptance: reconstructions from corrected images match those from defect-free images.

Reference phantom on a small grid, six pinhole views over 120 degrees rendered by ``sim.render``, each
view's image scaled to a 3000-count peak (one factor for all views) and recorded through its own
simulated camera with every defect (16 noisy frames, averaged by the streaming pass).
"""

from functools import cache

import numpy as np

from reconstruction import Grid, PinholeCamera, quality, reconstruct, reference_phantom
from reconstruction.preprocess import (
    CorrectionChain,
    CorrectionInputs,
    PreprocessConfig,
    corrected_bin_images,
    fit_response,
)
from sim.camera_defects import CameraDefects
from sim.render import render
from tests.preprocess_setup import LEVELS_COUNTS, rms_fraction

GRID = Grid(x_mm=(-6, 6), y_mm=(-7, 7), z_mm=(-6, 6), voxels_per_mm=4)
SHAPE = (96, 96)
N_FRAMES = 16


def cameras() -> list[PinholeCamera]:
    return [
        PinholeCamera.look_at(
            (1000 * np.sin(t), 0.0, 1000 * np.cos(t)),
            (0.0, 0.0, 0.0),
            focal_length_mm=17.0,
            pixel_pitch_mm=0.0025,
            image_shape=SHAPE,
            principal_point_px=(48, 48),
        )
        for t in np.radians(np.linspace(-60, 60, 6))
    ]


def view_inputs(cam: CameraDefects) -> CorrectionInputs:
    dark = cam.dark_stack(32).mean(axis=0)
    raw_flats = np.stack([s.mean(axis=0) for s in cam.flat_stacks(LEVELS_COUNTS, 8)])
    response = fit_response(
        raw_flats - dark, LEVELS_COUNTS / LEVELS_COUNTS.max(), valid=raw_flats < 0.97 * 4095
    )
    return CorrectionInputs(dark=dark, background=cam.background_stack(32).mean(axis=0), response=response)


@cache
def setup():
    """(truth, cameras, clean images, raw mean images, corrected images, dark-subtracted images)."""
    truth = reference_phantom(GRID)
    cams = cameras()
    clean = render(truth, GRID, cams)
    scale = 3000.0 / max(float(image.max()) for image in clean)
    clean = [image * scale for image in clean]
    raw, corrected, dark_only = [], [], []
    dark_config = PreprocessConfig(linearity=False, flat=False, background=False, hot_pixels=False)
    for view, image in enumerate(clean):
        defects = CameraDefects(SHAPE, seed=100 + view)
        frames = defects.apply(np.broadcast_to(image, (N_FRAMES, *SHAPE)))
        raw.append(frames.mean(axis=0))
        inputs = view_inputs(defects)
        chain = CorrectionChain(PreprocessConfig(), inputs)
        corrected.append(corrected_bin_images(frames, chain)[0].images[0])
        dark_only.append(CorrectionChain(dark_config, inputs).correct_mean(raw[-1]).images)
    return truth, cams, clean, raw, corrected, dark_only


def q_of(images) -> float:
    truth, cams, *_ = setup()
    return quality(reconstruct(list(images), cams, GRID, iterations=5, progress=False), truth)


def test_corrected_images_match_the_defect_free_images():
    _, _, clean, raw, corrected, _ = setup()
    peak = max(float(image.max()) for image in clean)
    for c, r, k in zip(clean, raw, corrected, strict=True):
        assert np.sqrt(np.mean((k - c) ** 2)) / peak < 0.01
        assert rms_fraction(r, c) > 0.02


def test_reconstruction_quality_from_corrected_images():
    _, _, clean, raw, corrected, dark_only = setup()
    q_clean, q_corrected, q_raw, q_dark = q_of(clean), q_of(corrected), q_of(raw), q_of(dark_only)
    print(
        f"Q clean {q_clean:.4f}, corrected {q_corrected:.4f}, uncorrected {q_raw:.4f}, dark only {q_dark:.4f}"
    )
    assert abs(q_corrected - q_clean) < 0.01
    assert q_clean - q_raw > 0.015 and q_clean - q_dark > 0.015


def test_cropped_images_reconstruct_with_cropped_cameras():
    """A crop that keeps the flame, with the cameras shifted by chain.crop_camera, reconstructs alike."""
    from reconstruction import Projector

    truth, cams, clean, *_ = setup()
    config = PreprocessConfig(
        crop={"rows": [3, 93], "cols": [5, 91]},
        dark=False,
        linearity=False,
        flat=False,
        background=False,
        hot_pixels=False,
    )
    chain = CorrectionChain(config, CorrectionInputs(dark=np.zeros(SHAPE)))
    cropped = [chain.correct_mean(image).images for image in clean]
    cropped_cams = [chain.crop_camera(cam) for cam in cams]
    points = np.random.default_rng(0).uniform(-5, 5, (50, 3))
    for cam, crop_cam in zip(cams, cropped_cams, strict=True):
        assert crop_cam.image_shape == (90, 86)
        assert np.allclose(crop_cam.project(points), cam.project(points) - [5, 3])
        assert np.allclose(crop_cam.as_rational().evaluate(points), crop_cam.project(points), atol=1e-9)
    full = Projector(cams, GRID).forward(truth)
    assert np.allclose(
        Projector(cropped_cams, GRID).forward(truth)[0][5:-5, 5:-5], full[0][8:88, 10:86], atol=1e-3
    )
    q_full = quality(reconstruct(clean, cams, GRID, iterations=5, progress=False), truth)
    q_cropped = quality(reconstruct(cropped, cropped_cams, GRID, iterations=5, progress=False), truth)
    assert abs(q_cropped - q_full) < 0.01
