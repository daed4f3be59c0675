"""The simulated flame (sim/flame.py) and what the simulated camera sees of it (sim/flame_camera.py)."""

from __future__ import annotations

import numpy as np
import pytest
from test_optics import _hand_trace

from foundation.config import default_sim_rig
from reconstruction.grid import Grid
from sim.annulus import AnnulusAcoustics
from sim.flame import FlameAcoustics, VFlame, envelopes, phase_bin_truth, state_coefficients
from sim.flame_camera import FlameFrames, render_basis, view_camera
from sim.optics import RefractedCamera, fused_silica_index, hinge_pinhole
from sim.render import render

RIG = default_sim_rig()
FLAME = VFlame()
COARSE = Grid((-20.0, 20.0), (0.0, 44.0), (-20.0, 20.0), voxels_per_mm=1.0)
SPIN = (400.0 + 0j, 0j)  # a pure ACW spinning mode, 400 Pa


def halves(volume: np.ndarray, grid: Grid) -> tuple[float, float]:
    x = grid.axis_mm(0)
    return float(volume[x < 0].sum()), float(volume[x > 0].sum())


def test_mean_flame_is_a_v_flame_on_the_bluff_body_rim():
    points = np.array([[6.5, 0.5 + 20.0 * 0, 0.0], [6.5 + 20 * np.tan(np.radians(12)), 20.5, 0.0],
                       [0.0, 20.5, 0.0], [15.0, 20.5, 0.0], [0.0, 20.5, -6.5 - 20 * np.tan(np.radians(12))]])  # fmt: skip
    e = FLAME.mean(points)
    assert e[0] == 0.0  # the root of the sheet (envelope zero at s = 0)
    assert e[1] == pytest.approx(np.sin(np.pi * 0.5) ** 2, rel=1e-6) and e[4] == pytest.approx(e[1])
    assert e[2] == 0.0 and e[3] == 0.0  # hollow, and nothing outside the sheet
    off = VFlame(base_mm=(2.0, 0.5, 0.0), axis=(0.1, 1.0, 0.0))  # an off-centre, tilted bluff body
    basis = off.basis(COARSE, 955.0)
    left, right = halves(basis[0], COARSE)
    assert right > 1.1 * left


def test_forced_field_varies_with_phase_and_nodal_line_and_stays_positive():
    basis = FLAME.basis(COARSE, 955.0)
    phases = np.radians(np.arange(0, 360, 15))
    spin = state_coefficients(FLAME, phases, *SPIN)
    volumes = [basis[0] + np.tensordot(c, basis[1:], axes=1) for c in spin]
    assert min(v.min() for v in volumes) >= 0.0
    totals = np.array([v.sum() for v in volumes])
    swing = (totals.max() - totals.min()) / totals.mean()
    assert 0.05 < swing < 0.6  # the heat release breathes over the cycle
    asym = np.array([np.subtract(*halves(v, COARSE)) for v in volumes]) / totals
    assert asym.max() - asym.min() > 0.05  # the two sides respond differently during the cycle
    # the CW spin hits the flame from the other side: the asymmetry is mirrored
    cw = state_coefficients(FLAME, phases, 0j, 400.0 + 0j)
    asym_cw = np.array([np.subtract(*halves(basis[0] + np.tensordot(c, basis[1:], axes=1), COARSE))
                        for c in cw]) / totals  # fmt: skip
    np.testing.assert_allclose(asym_cw, -asym, atol=1e-3)
    # a standing mode: at its pressure antinode symmetric, at its node only the asymmetric response
    standing = (200.0 + 0j, 200.0 + 0j)
    p, u = envelopes(*standing, 0.0, np.array([0.0, np.pi / 2]))
    assert abs(u[0]) < 1e-9 and abs(p[1]) < 1e-9
    at_antinode = state_coefficients(FLAME, phases, *standing, nodal_angle_rad=0.0)
    at_node = state_coefficients(FLAME, phases, *standing, nodal_angle_rad=np.pi / 2)
    assert np.abs(at_antinode[:, 2:]).max() < 1e-9 and np.abs(at_antinode[:, :2]).max() > 0.5
    assert np.abs(at_node[:, :2]).max() < 1e-9 and np.abs(at_node[:, 2:]).max() > 0.5


def test_truth_for_a_phase_bin_is_the_mean_over_its_frames():
    basis = FLAME.basis(COARSE, 955.0)
    rng = np.random.default_rng(1)
    n = 400
    phases = rng.uniform(0, 2 * np.pi, n)
    nodal = rng.uniform(0, 2 * np.pi, n)  # the nodal line turns during the recording
    coeffs = np.vstack([state_coefficients(FLAME, p, 300.0 + 0j, 90.0 + 0j, nodal_angle_rad=a)
                        for p, a in zip(phases, nodal, strict=True)])  # fmt: skip
    lo, hi = np.radians(345.0), np.radians(15.0)  # a bin across zero
    inside = (phases >= lo) | (phases < hi)
    brute = np.mean([FLAME.volume(COARSE, c, 955.0) for c in coeffs[inside]], axis=0)
    truth = phase_bin_truth(basis, coeffs, phases, lo, hi)
    np.testing.assert_allclose(truth, brute, rtol=1e-4, atol=1e-6)
    other = phase_bin_truth(basis, coeffs, phases, np.radians(165.0), np.radians(195.0))
    assert np.abs(other - truth).max() > 0.05 * truth.max()  # different bins, different truths
    with pytest.raises(ValueError, match="no frame"):
        phase_bin_truth(basis, coeffs[:1], np.array([1.0]), 2.0, 2.5)


def test_renderer_refraction_matches_the_hand_traced_ray():
    """A small blob at the end of a ray traced by hand through both glass surfaces (tests/test_optics.py)
    renders, through the refracting camera, where the hand-traced ray direction points."""
    d, point, _, _ = _hand_trace(1.5, fused_silica_index(310.0))
    base = hinge_pinhole(0.0)
    camera = RefractedCamera(base, view_camera(RIG, 0.0).enclosure, 310.0)
    grid = Grid(*[(c - 17 / 16, c + 17 / 16) for c in point], voxels_per_mm=8.0)  # voxel 8 centred on it
    # a Gaussian blob (sigma 0.2 mm, 2 px) centred on the traced point: smooth at the pixel scale, so the
    # pixel sampling of the line-integral image does not move its centroid (a single voxel, a 2.5 px
    # wide hat, moves by 0.02 px)
    x, y, z = grid.centres_mm()
    blob = np.exp(-((x - point[0]) ** 2 + (y - point[1]) ** 2 + (z - point[2]) ** 2) / (2 * 0.2**2))
    blob = blob.astype(np.float32)
    expected = base.project((base.centre_mm + 50.0 * d)[None, :])[0]
    straight = base.project(point[None, :])[0]
    images = [render(blob, grid, [camera])[0]]
    basis = np.zeros((5, *grid.shape), np.float32)
    basis[0] = blob
    images.append(render_basis(basis, grid, camera, depth_blur=False)[0])
    v, u = np.mgrid[0 : base.image_shape[0], 0 : base.image_shape[1]]
    for image in images:
        centroid = np.array([(u * image).sum(), (v * image).sum()]) / image.sum()
        assert np.linalg.norm(centroid - expected) < 0.02
        assert np.linalg.norm(centroid - straight) > 0.1  # the glass moved it visibly


def _forced_acoustics() -> FlameAcoustics:
    acoustics = AnnulusAcoustics.from_rig(RIG)
    for channel, phase in ((1, 0.0), (2, 90.0), (3, 180.0), (4, 270.0)):  # a spinning drive
        acoustics.set_drive(channel, 1.0, phase, 955.0, True)
    return FlameAcoustics(acoustics, RIG.burners.azimuths_deg[0])


def test_flame_images_vary_with_the_phase_and_follow_the_cycle():
    acoustics = _forced_acoustics()
    frames = FlameFrames(RIG, acoustics, lambda: True, lambda: 30.0, noise=None)
    period = 1 / 955.0
    t = 0.1 + period * np.r_[np.arange(8) / 8, 1.0]
    images = frames(t, (400, 640)).astype(float)
    assert images.shape == (9, 400, 640) and images.max() > 1000  # a bright flame in 12 bits
    totals = images.sum(axis=(1, 2))
    assert (totals[:8].max() - totals[:8].min()) / totals.mean() > 0.05
    cols = images.shape[2]
    lr = (images[:, :, : cols // 2].sum(axis=(1, 2)) - images[:, :, cols // 2 :].sum(axis=(1, 2))) / totals
    assert lr[:8].max() - lr[:8].min() > 0.03  # the asymmetric response shows in the images
    # one cycle later the same image (the nodal line turns by 30 rad/s x 1 ms: about 2 degrees)
    assert np.abs(images[8] - images[0]).mean() < 0.1 * np.abs(images[4] - images[0]).mean()
    expected = frames.expected(t[:1], (400, 640))[0]
    np.testing.assert_allclose(images[0], np.clip(np.rint(expected), 0, 4095), atol=1.0)
    dark = FlameFrames(RIG, acoustics, lambda: False, lambda: 30.0)(t[:2], (40, 64))
    assert dark.dtype == np.uint16 and 20 < dark.mean() < 60  # no flame: the intensifier's dark counts


def test_optional_self_reflection_adds_a_fainter_mirrored_flame():
    grid = Grid((-20.0, 20.0), (0.0, 44.0), (-20.0, 20.0), voxels_per_mm=1.0)
    basis = FLAME.basis(grid, 955.0)
    camera = view_camera(RIG, 40.0).tabulated((-22, 0, -62), (22, 46, 22), 4.0)
    plain = render_basis(basis, grid, camera)[0]
    reflected = render_basis(basis, grid, camera, reflection_fraction=0.2)[0]
    extra = reflected - plain
    assert extra.min() > -1e-6 and 0.05 < extra.sum() / plain.sum() <= 0.2  # part of it leaves the view
    cols = np.arange(plain.shape[1])
    # seen from +40 degrees, the mirror image 40 mm behind the flame appears shifted sideways
    shift = (extra.sum(axis=0) @ cols) / extra.sum() - (plain.sum(axis=0) @ cols) / plain.sum()
    assert abs(shift) > 5.0


def test_frames_show_the_flame_as_it_was_when_exposed_not_when_read_out():
    acoustics = _forced_acoustics()
    state = {"lit": True, "angle": 30.0}
    frames = FlameFrames(RIG, acoustics, lambda: state["lit"], lambda: state["angle"], noise=None)
    t = 0.2 + np.arange(6) / 10000.0
    render = frames.capture(t, (40, 64))
    state["lit"], state["angle"] = False, -30.0  # the flame is put out and the camera moved before readout
    late = render(0, 6).astype(float)
    assert late.shape == (6, 40, 64)
    state["lit"], state["angle"] = True, 30.0
    now = frames(t, (40, 64)).astype(float)
    np.testing.assert_allclose(late, now, atol=1.0)  # the same scene: lit, at 30 deg
    assert late.max() > 500
    assert [r.view_angle_deg for r in frames.truth_log] == [30.0, 30.0]  # one record per exposure batch
