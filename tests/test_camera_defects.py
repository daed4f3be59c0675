"""The simulated camera defects: reproducible, each defect where and as large as documented."""

import numpy as np

from sim.camera_defects import CameraDefects, DefectParameters


def test_same_seed_same_maps_and_frames():
    a, b = CameraDefects((40, 50), seed=3), CameraDefects((40, 50), seed=3)
    assert np.array_equal(a.gain, b.gain) and np.array_equal(a.hot, b.hot)
    assert np.array_equal(a.dark_stack(4), b.dark_stack(4))
    assert not np.array_equal(a.gain, CameraDefects((40, 50), seed=4).gain)


def test_maps_follow_the_parameters():
    cam = CameraDefects((200, 300), seed=1)
    p = cam.params
    assert abs(np.median(cam.gain) - 1.0) < 1e-12
    assert cam.gain[0, 0] < 0.75 * cam.gain[100, 150]  # vignetting: corners darker than the centre
    assert abs(cam.hot.sum() - p.hot_fraction * cam.gain.size) <= 1
    assert abs(cam.dead.sum() - p.dead_fraction * cam.gain.size) <= 1
    assert not np.any(cam.hot & cam.dead)
    assert abs(cam.dark.mean() - p.dark_level_counts) < 1.0
    assert cam.glow.max() <= p.glow_peak_counts and cam.glow[-1].mean() > 5 * cam.glow[0].mean()


def test_frames_carry_each_defect():
    cam = CameraDefects((60, 80), seed=2)
    light = np.full((8, 60, 80), 2000.0)
    frames = cam.apply(light, glow=False).astype(float)
    good = ~cam.bad_pixels
    expected = cam.dark + 2000.0 * cam.gain / (1.0 + 2000.0 * cam.gain / cam.saturation)
    assert np.abs(frames.mean(axis=0) - expected)[good].max() < 3.0  # read noise 2 / sqrt(8), rounding
    assert np.all(frames.mean(axis=0)[good] < cam.dark[good] + 2000.0 * cam.gain[good])  # compressed
    assert np.abs(frames[:, cam.dead].mean(axis=0) - cam.dark[cam.dead]).max() < 3.0  # dead: dark only
    assert np.all(frames[:, cam.hot].mean(axis=0) > 1000.0)  # hot: stuck high
    assert frames.max() <= 4095


def test_no_defects_gives_the_image_back():
    none = DefectParameters(
        dark_level_counts=0,
        dark_column_pattern_counts=0,
        dark_pixel_pattern_counts=0,
        glow_peak_counts=0,
        vignetting_edge=1.0,
        prnu_rms=0.0,
        saturation_counts=(1e30, 1e30),
        hot_fraction=0,
        dead_fraction=0,
        read_noise_counts=0,
    )
    cam = CameraDefects((20, 30), seed=0, params=none)
    image = np.random.default_rng(0).uniform(0, 4000, (20, 30))
    assert np.array_equal(cam.apply(image), np.rint(image).astype(np.uint16))


def test_the_simulator_does_not_import_the_correction():
    import ast
    from pathlib import Path

    import sim.camera_defects

    tree = ast.parse(Path(sim.camera_defects.__file__).read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not any(name and name.startswith("reconstruction") for name in imported)
