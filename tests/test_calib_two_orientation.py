"""Two-orientation calibration of the wide views through the simulated enclosure."""

import numpy as np
import pytest

from benchmarks.bench_calib_rescue import MAIN, PLATE, SMALL, STEPS, reference_calibration
from reconstruction.calib_diagnostics.accuracy import volume_accuracy
from reconstruction.calib_diagnostics.framed import FramedCamera, PlatePose
from reconstruction.calib_diagnostics.two_orientation import (
    along_normal,
    calibrate_wide_view,
    link_joint,
    observe_turned,
)
from reconstruction.calibration import PlatePlacement, calibrate_view, observe_plate
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.io import camera_from_dict
from reconstruction.cameras.polynomial import PolynomialCamera
from reconstruction.cameras.rational import RationalCamera
from sim.calib_scenes import render_view, rig_camera, traverse_placements

TURNED_NOMINAL = PlatePlacement((0.0, 25.0, 0.0), 40.0)
TURNED_TRUE = PlatePlacement((0.6, 25.4, -0.5), 40.7)  # the operator's turn is not exact


@pytest.fixture(scope="module")
def rig():
    link, wide, mid = (rig_camera(a, **SMALL) for a in (20.0, 70.0, 30.0))
    main = traverse_placements(MAIN, STEPS)
    turned = traverse_placements(TURNED_TRUE, STEPS)
    m_link = [observe_plate(render_view(link, PLATE, p), PLATE, p, view_angle_deg=20.0) for p in main]
    t_link = along_normal(
        [observe_turned(render_view(link, PLATE, p), PLATE, 20.0, 40.0, "link") for p in turned], STEPS
    )
    fit, link_cal = link_joint(m_link, t_link, link.image_shape, TURNED_NOMINAL)
    wide_main = [render_view(wide, PLATE, p) for p in main]
    t_wide = along_normal(
        [observe_turned(render_view(wide, PLATE, p), PLATE, 70.0, 40.0, "wide") for p in turned], STEPS
    )
    wide_cal = calibrate_wide_view(
        t_wide,
        wide.image_shape,
        fit.pose,
        plate=PLATE,
        main_images=wide_main,
        main_placements=main,
        view="theta=+70",
    )
    mid_cal = calibrate_view(
        [render_view(mid, PLATE, p) for p in main],
        PLATE,
        placements=main,
        view_angle_deg=30.0,
        model="rational",
    )
    return {
        "link": link,
        "wide": wide,
        "mid": mid,
        "fit": fit,
        "link_cal": link_cal,
        "wide_cal": wide_cal,
        "mid_cal": mid_cal,
        "wide_main": wide_main,
        "main": main,
    }


def test_link_pose_found_through_the_link_view(rig):
    fit = rig["fit"]
    assert fit.dot_error_mm(PLATE, TURNED_TRUE) < 0.02  # the nominal turn is 1 mm / 0.7 degrees off
    assert fit.dot_error_mm(PLATE, TURNED_NOMINAL) > 0.5
    assert fit.rms_px < 0.05
    assert volume_accuracy(rig["link_cal"].camera, rig["link"]).rms_px < 0.03


def test_two_orientation_brings_70_degrees_within_15x_of_30_degrees(rig):
    """The wide-view criterion, in the global frame on the reconstruction volume (measured: 0.019 against
    0.017 px)."""
    assert rig["wide_cal"].model == "rational"
    wide = volume_accuracy(rig["wide_cal"].camera, rig["wide"]).rms_px
    mid = volume_accuracy(rig["mid_cal"].camera, rig["mid"]).rms_px
    assert wide < 1.5 * mid


def test_single_orientation_fails_or_is_worse_at_70_degrees(rig):
    mid = volume_accuracy(rig["mid_cal"].camera, rig["mid"]).rms_px
    two = volume_accuracy(rig["wide_cal"].camera, rig["wide"]).rms_px
    try:
        single = {
            model: calibrate_view(
                rig["wide_main"], PLATE, placements=rig["main"], view_angle_deg=70.0, model=model
            ).camera
            for model in ("polynomial", "rational")
        }
    except CalibrationError:
        return
    # measured with a 3-position traverse: the polynomial 0.18 px, the rational model 0.032 px, against
    # 0.017 px at +30: the polynomial is several times worse, the rational one outside the 1.5x bound
    assert volume_accuracy(single["polynomial"], rig["wide"]).rms_px > 3.0 * mid
    assert volume_accuracy(single["rational"], rig["wide"]).rms_px > max(1.5 * mid, 1.3 * two)


def test_rational_model_limit_at_70_degrees_is_far_below_the_polynomial(rig):
    """Fitted to the exact projection of the volume: what the model itself can do through the glass."""
    limit = {
        model: volume_accuracy(reference_calibration(70.0, model), rig["wide"]).rms_px
        for model in ("polynomial", "rational")
    }
    assert limit["rational"] < 0.01 < 0.1 < limit["polynomial"]  # measured 0.003 and 0.18 px


@pytest.mark.parametrize("model", [PolynomialCamera, RationalCamera])
def test_framed_camera_rational_form_matches_projection(rig, model):
    pts = np.random.default_rng(1).uniform([-20, 0, -20], [20, 50, 20], (120, 3))
    enclosure = rig["link"].enclosure
    pts = pts[enclosure.radius_of(pts) < enclosure.inner_radius_mm - 2.0]  # the glass is a discontinuity
    local = model.fit(pts, rig["link"].project(pts), rig["link"].image_shape, 3, z_order=2)
    pose = PlatePose.from_placement(TURNED_TRUE)
    framed = FramedCamera(local, pose)
    rm = framed.as_rational()
    q = np.random.default_rng(2).uniform([-15, 5, -15], [15, 45, 15], (20, 3))
    x, y, z = q.T
    powers = [[x**a * y**b * z**c for c in range(4)] for a in range(4) for b in range(4)]
    mono = np.array(powers).reshape(4, 4, 4, -1)
    u = np.einsum("abc,abcn->n", rm.cu, mono) / np.einsum("abc,abcn->n", rm.cw, mono)
    v = np.einsum("abc,abcn->n", rm.cv, mono) / np.einsum("abc,abcn->n", rm.cw, mono)
    assert np.max(np.abs(np.stack([u, v], 1) - framed.project(q))) < 1e-6
    assert np.array_equal(camera_from_dict(framed.to_dict()).project(q), framed.project(q))  # camera_io
