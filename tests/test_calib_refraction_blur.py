"""Refraction map, polynomial orders and the blur measure on simulated plates."""

import functools

import numpy as np
import pytest

from reconstruction.calib_diagnostics.refraction import displacement_map, order_residuals
from reconstruction.calib_diagnostics.sharpness import sharpness_map
from reconstruction.calibration import PLATES, PlatePlacement, observe_plate
from reconstruction.cameras.errors import CalibrationError
from sim.calib_scenes import ClippedPlate, PlateFrameTable, render_view, rig_camera
from sim.plate import render_plate

PLATE = PLATES["design-dual-plane"]
SMALL = {"pixel_pitch_mm": 0.04, "image_shape": (200, 320)}
MAIN = PlatePlacement((0.0, 25.0, 0.0))


def _pair(theta):
    cams = [rig_camera(theta, enclosure=e, **SMALL) for e in (True, False)]
    obs = [observe_plate(render_view(c, PLATE, MAIN), PLATE, MAIN, view_angle_deg=theta) for c in cams]
    return cams, obs


def test_glass_pushes_dots_outwards_at_normal_view():
    (glass, _), (with_glass, without) = _pair(0.0)
    m = displacement_map(with_glass, without, 0.0)
    centre_u = (glass.image_shape[1] - 1) / 2
    off = m.without_px[:, 0] - centre_u
    side = np.abs(off) > 50
    # thesis 5.2: at theta = 0 the dots move outwards on each side of the image
    assert np.all(np.sign(m.displacement_px[side, 0]) == np.sign(off[side]))
    # the true displacement is the difference of the exact projections
    true = glass.project(with_glass.dots.world_mm)
    assert np.sqrt(np.mean((with_glass.image_px - true) ** 2)) < 0.05


def test_orders_2_to_5_against_view_angle():
    (glass, _), (with_glass, _) = _pair(30.0)
    res = order_residuals([with_glass], glass.image_shape, 30.0, True, truth=glass)
    assert [r.order for r in res] == [2, 3, 4, 5]
    by = {r.order: r for r in res}
    assert by[3].fit_rms_px < by[2].fit_rms_px
    assert np.isfinite(by[3].inside_rms_px) and np.isfinite(by[3].outside_rms_px)
    # 49 dots in view cannot determine an order-5 polynomial (36 coefficients per axis): refused, said why
    assert "needs at least" in by[5].refused and np.isnan(by[5].fit_rms_px)


def test_displacement_needs_common_dots():
    (_, _), (with_glass, without) = _pair(0.0)
    empty = type(without)(
        without.view,
        without.placement,
        without.dots.select(np.arange(2)),
        without.image_px[:2],
        without.detected,
        without.parallax_pitch,
    )
    with pytest.raises(CalibrationError, match="only 2 dots"):
        displacement_map(with_glass, empty, 0.0)


@functools.cache
def _table(theta):
    cam = rig_camera(theta, **SMALL)
    plate = ClippedPlate(PLATE, cam.enclosure)
    return plate, PlateFrameTable(cam, plate, MAIN)


def _uniform_blur(theta, sigma):
    plate, table = _table(theta)
    return render_plate(
        table, plate, MAIN, supersample=2, blur_sigma_px=sigma, noise_std=2.0, rng=np.random.default_rng(0)
    )


def test_edge_sigma_grows_with_the_blur():
    medians = [float(np.median(sharpness_map(_uniform_blur(0.0, s)).sigma_px)) for s in (0.5, 1.0, 2.0, 3.0)]
    assert np.all(np.diff(medians) > 0.3)
    # within the edge model's range (blur below the dot radius, 6 px here) it reads the blur
    assert medians[2] == pytest.approx(2.0, abs=0.3)


def test_defocus_at_wide_view_is_mapped_and_f8_is_sharper():
    m28 = sharpness_map(render_view(rig_camera(70.0, **SMALL), PLATE, MAIN))
    m8 = sharpness_map(render_view(rig_camera(70.0, f_number=8.0, **SMALL), PLATE, MAIN))
    assert np.median(m8.sigma_px) < 0.75 * np.median(m28.sigma_px)
    # the ends of the plate, far from focus, are the blurred ones
    centre = (320 - 1) / 2
    far = np.abs(m28.centres_px[:, 0] - centre) > 60
    assert np.median(m28.sigma_px[far]) > 1.3 * np.median(m28.sigma_px[~far])


def test_too_blurred_view_predicted_to_fail():
    m = sharpness_map(_uniform_blur(70.0, 8.0))
    assert m.predicted_to_fail
    assert not sharpness_map(_uniform_blur(0.0, 1.0)).predicted_to_fail


@pytest.mark.parametrize("f_number", [2.8, 8.0])
def test_depth_of_field_from_a_traverse(f_number):
    from reconstruction.calib_diagnostics.depth_of_field import fit_depth_of_field, predict_view
    from sim.calib_scenes import dot_blur_sigma_px, traverse_placements

    cam = rig_camera(0.0, f_number=f_number, **SMALL)
    offsets = [-30.0, -20.0, -10.0, 0.0, 10.0]
    dof = fit_depth_of_field(
        [render_view(cam, PLATE, p) for p in traverse_placements(MAIN, offsets)], offsets
    )
    true_k = (
        np.mean(dot_blur_sigma_px(cam, PLATE, MAIN.shifted((0, 0, 20))) - dot_blur_sigma_px(cam, PLATE, MAIN))
        / 20
    )
    assert dof.k_px_per_mm == pytest.approx(true_k, rel=0.15)
    assert abs(dof.focus_mm) < 5.0  # focused on the burner axis
    # the plate facing theta = 0 seen from 70 degrees: its ends leave the depth of field at f/2.8 only
    wide = rig_camera(70.0, f_number=f_number, **SMALL)
    plate = ClippedPlate(PLATE, wide.enclosure)
    dots = plate.dots(MAIN)
    uv = wide.project(dots.world_mm)
    seen = (
        np.all(np.isfinite(uv), axis=1)
        & (uv[:, 0] >= 0)
        & (uv[:, 0] < 320)
        & (uv[:, 1] >= 0)
        & (uv[:, 1] < 200)
    )
    pred = predict_view(dof, uv[seen], dots.local_mm[seen, 0], 1.25 * 5.0, 70.0)
    if f_number == 2.8:
        assert pred.resolvable < 0.75 * pred.dots_in_view
    else:
        assert pred.resolvable == pred.dots_in_view
