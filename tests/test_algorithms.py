"""reconstruct(): MART, SMART, SART, SIRT and first guesses on the reference phantom; errors; robustness."""

import numpy as np
import pytest
from recon_setup import arc_cameras, clean_quality, small_setup

from reconstruction import Grid, PinholeCamera, Projector, ReconstructionError, quality, reconstruct
from reconstruction.algorithms.first_guess import mfg
from reconstruction.algorithms.mart import mart_sweep, pixel_mart
from sim.render import render


def damaged_quality(setup, images, **options):
    grid, truth, cams, _ = setup
    return quality(reconstruct(images, cams, grid, progress=False, **options), truth)


def test_mart_five_iterations_after_mfg_reaches_thesis_quality():
    """The thesis's phantom set-up at full size: 96 x 112 x 96 voxels, 13 views over 120 degrees."""
    q_mfg = clean_quality("thesis", iterations=0)
    q_mart = clean_quality("thesis", method="mart", iterations=5)
    assert q_mart >= 0.95 > q_mfg


@pytest.mark.parametrize("method, iterations, relaxation", [("smart", 10, 1.5), ("sart", 3, 1.0)])
def test_smart_and_sart_reach_093(method, iterations, relaxation):
    assert clean_quality("thesis", method=method, iterations=iterations, relaxation=relaxation) >= 0.93


def test_sirt_and_uniform_first_guess_improve_on_their_start():
    assert clean_quality("small", method="sirt", iterations=5) > clean_quality("small", iterations=0) + 0.1
    assert clean_quality("small", first_guess="uniform", iterations=3) > (
        clean_quality("small", first_guess="uniform", iterations=0) + 0.3
    )


def test_one_zero_pixel_inside_the_flame_does_not_blank_its_line_of_sight():
    setup = small_setup()
    images = setup[3]
    base = clean_quality("small")
    k = len(images) // 2
    for value in (0.0, -5.0):
        damaged = [img.copy() for img in images]
        damaged[k][np.unravel_index(np.argmax(damaged[k]), damaged[k].shape)] = value
        assert abs(damaged_quality(setup, damaged) - base) <= 0.005


def reflection_strip(image):
    """50 rows x 100 cols carrying 30 % of the image sum, centred on its intensity centroid."""
    rows, cols = np.indices(image.shape)
    total = image.sum()
    r0 = int(round((rows * image).sum() / total))
    c0 = int(round((cols * image).sum() / total))
    strip = np.zeros_like(image)
    strip[r0 - 25 : r0 + 25, c0 - 50 : c0 + 50] = 0.3 * total / (50 * 100)
    return image + strip


def test_an_error_in_the_view_processed_last_hurts_mart_most():
    setup = small_setup()
    images = setup[3]
    k = len(images) // 2
    others = tuple(v for v in range(len(images)) if v != k)
    bad = list(images)
    bad[k] = reflection_strip(images[k])
    first, last = (k, *others), (*others, k)
    cost_first = clean_quality("small", view_order=first) - damaged_quality(setup, bad, view_order=first)
    cost_last = clean_quality("small", view_order=last) - damaged_quality(setup, bad, view_order=last)
    assert cost_last >= max(2 * cost_first, 0.01)


@pytest.fixture(scope="module")
def tiny():
    """8^3 voxels, 3 views of 40x40 px, a rendered blob."""
    grid = Grid((-0.5, 0.5), (-0.5, 0.5), (-0.5, 0.5), voxels_per_mm=8)
    x, y, z = grid.centres_mm()
    truth = np.exp(-((x - 0.1) ** 2 + y**2 + (z + 0.05) ** 2) / 0.05).astype(np.float32)
    cams = arc_cameras(3, image_shape=(40, 40))
    projector = Projector(cams, grid)
    images = projector.stack(render(truth, grid, cams))
    return grid, truth, projector, images


def test_block_mart_equals_pixel_mart_when_each_view_has_one_pixel(tiny):
    grid, truth, projector, images = tiny
    valid = np.zeros_like(projector.valid)
    valid[:, 20, 20] = valid[:, 18, 22] = 0
    valid[:, 19, 21] = 1
    start = mfg(projector, images)
    reference = pixel_mart(projector, start, images, valid, 1.0, [0, 1, 2], iterations=2)
    block = start.copy()
    for _ in range(2):
        mart_sweep(projector, block, images, valid, 1.0, [0, 1, 2])
    changed = np.abs(reference - start) > 1e-3 * start.max()
    assert changed.sum() >= 8  # the footprints of one pixel in three views
    assert block == pytest.approx(reference, rel=1e-4, abs=1e-7)


def test_block_mart_agrees_with_the_thesis_pixel_mart(tiny):
    grid, truth, projector, images = tiny
    valid = projector.valid & (images > 0)
    start = mfg(projector, images)
    reference = pixel_mart(projector, start, images, valid, 1.0, [0, 1, 2], iterations=3)
    block = start.copy()
    for _ in range(3):
        mart_sweep(projector, block, images, valid, 1.0, [0, 1, 2])
    residual = [np.abs(projector.forward_stack(v) - images).sum() for v in (start, block, reference)]
    assert residual[1] < 0.5 * residual[0] and residual[2] < 0.5 * residual[0]
    assert quality(block, reference) > 0.99
    assert abs(quality(block, truth) - quality(reference, truth)) < 0.02


def test_progress_bar_only_when_asked(tiny, capsys):
    grid, truth, projector, images = tiny
    imgs = projector.unstack(images)
    reconstruct(imgs, projector.cameras, grid, iterations=1, progress=False)
    assert "MART" not in capsys.readouterr().err
    reconstruct(imgs, projector.cameras, grid, iterations=1, progress=True)
    assert "MART" in capsys.readouterr().err


def test_bad_inputs_get_clear_errors(tiny):
    grid, truth, projector, images = tiny
    cams = projector.cameras
    imgs = projector.unstack(images)
    cases = [
        (dict(images=imgs[:2]), "got 2 images for 3 cameras"),
        (dict(images=[imgs[0], imgs[1], np.zeros((40, 41))]), r"images\[2\] has shape \(40, 41\)"),
        (dict(images=[imgs[0], np.full((40, 40), np.nan), imgs[2]]), r"images\[1\] contains NaN"),
        (dict(images=[np.zeros((40, 40))] * 3), "no pixel is positive"),
        (dict(method="art"), "method = 'art'"),
        (dict(first_guess="zeros"), "first_guess"),
        (dict(iterations=-1), "iterations = -1"),
        (dict(iterations=2.5), "iterations = 2.5"),
        (dict(relaxation=0.0), "relaxation = 0.0"),
        (dict(skip_below=1.0), r"skip_below = 1.0: must be in \[0, 1\)"),
        (dict(skip_below=float("nan")), "skip_below = nan"),
        (dict(view_order=[0, 3]), r"view_order = \[0, 3\]"),
        (dict(mask=[np.ones((40, 40), bool)] * 2), "mask has 2 images for 3 cameras"),
        (
            dict(
                cameras=[
                    *cams[:2],
                    PinholeCamera.look_at(
                        (0, 0, 1000),
                        (500, 0, 0),
                        focal_length_mm=30,
                        pixel_pitch_mm=0.0025,
                        image_shape=(40, 40),
                    ),
                ]
            ),
            "camera 2 sees none of the volume",
        ),
    ]
    for overrides, fragment in cases:
        kwargs = dict(images=imgs, cameras=cams, grid=grid, progress=False) | overrides
        with pytest.raises(ReconstructionError, match=fragment):
            reconstruct(**kwargs)
    with pytest.raises(ReconstructionError, match="holds no voxel"):
        reconstruct(imgs, cams, Grid((0, 0.01), (0, 1), (0, 1)), progress=False)


def test_masked_pixels_are_ignored(tiny):
    grid, truth, projector, images = tiny
    imgs = projector.unstack(images)
    mask = [np.ones((40, 40), bool) for _ in imgs]
    mask[1][:, 25:] = False
    spoiled = [img.copy() for img in imgs]
    spoiled[1][:, 25:] += 50.0 * images.max()
    masked = reconstruct(spoiled, projector.cameras, grid, mask=mask, progress=False)
    clean = reconstruct(imgs, projector.cameras, grid, mask=mask, progress=False)
    assert masked == pytest.approx(clean, rel=1e-5, abs=1e-8)


def test_skip_below_zeroes_the_faint_first_guess_for_good_and_costs_little_q():
    """The explicit rule of dense first guesses: voxels whose MFG is below 5 % of its maximum start at
    zero and stay there (MART skips zeros); on images floored at 1e-3 of their peak (as after the
    pre-processing's epsilon floor, so that the MFG zeroes nothing) Q falls by less than 0.001."""
    grid, truth, cams, images = small_setup()
    floored = [np.maximum(im, 1e-3 * im.max()) for im in images]
    projector = Projector(cams, grid)
    first = mfg(projector, projector.stack(floored))
    faint = first < 0.05 * first.max()
    assert 0.3 < faint.mean() < 0.95 and first[faint].min() > 0  # the rule, not the MFG, zeroes them
    kept = reconstruct(floored, cams, grid, progress=False, skip_below=0.05)
    every = reconstruct(floored, cams, grid, progress=False)
    assert not kept[faint].any() and every[faint].all()
    assert quality(every, truth) - quality(kept, truth) < 0.001
