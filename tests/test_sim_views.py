"""Calibration through the simulated enclosure (the thesis's 5.2 findings, from the physics) and the
simulated camera serving plate and flame images over the link, as a calibration run records them."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from foundation.config import default_sim_rig
from foundation.runfile import RunWriter, open_run
from foundation.simlink import SimLinkClient, SimLinkError
from instruments.camera import CameraSettings, open_camera
from instruments.camera.sync import camera_run_attrs
from reconstruction.calibration import PLATES, calibrate_run, calibrate_view
from sim.flame_camera import CameraStand, PlateFrames, PlateState
from sim.serve import serving

RIG = default_sim_rig()
PLATE = PLATES["design-dual-plane"]
STATE = PlateState()  # the plate at (0, 25, 0) mm facing theta = 0
SHAPE = (400, 640)


@functools.cache
def plate_image(theta_deg: float, glass: bool) -> np.ndarray:
    """A mean calibration image through the optics at 550 nm: uneven lighting, the lens's depth-dependent
    defocus at f/11 (a stopped-down calibration: at f/2.8 the far side of the plate at 70 degrees blurs
    into merged dots, the thesis's failed outer calibrations) and the noise left after averaging."""
    frames = PlateFrames(RIG, f_number=11.0, enclosure=glass, supersample=1, noise=None)
    image = frames.image(theta_deg, SHAPE, STATE)
    return image + np.random.default_rng(int(theta_deg) + 100 + 1000 * glass).normal(0.0, 2.0, image.shape)  # noqa


def mean_residual_px(theta_deg: float, glass: bool, model: str) -> float:
    cal = calibrate_view(
        plate_image(theta_deg, glass), PLATE, placements=STATE.placement, model=model,
        view=f"theta={theta_deg:+.0f}", view_angle_deg=theta_deg,
    )  # fmt: skip
    assert len(cal.observations[0].dots) >= 30
    return float(cal.report.norms_px.mean())


def test_polynomial_calibration_degrades_at_70_degrees_through_the_glass():
    at_0, at_70 = mean_residual_px(0.0, True, "polynomial"), mean_residual_px(70.0, True, "polynomial")
    assert at_70 >= 3.0 * at_0, (at_0, at_70)


@pytest.mark.parametrize("theta_deg", [50.0, 70.0])
def test_pinhole_fit_through_the_glass_is_worse_at_wide_angles(theta_deg):
    with_glass = mean_residual_px(theta_deg, True, "pinhole")
    without = mean_residual_px(theta_deg, False, "pinhole")
    assert with_glass >= 3.0 * without, (with_glass, without)


def test_served_camera_records_the_plate_when_inserted_and_the_flame_otherwise(tmp_path):
    rig = default_sim_rig()
    rig.sim.frame_source = "flame"
    with serving(rig) as services:
        live, model = services.rig, services.model
        link = SimLinkClient(*services.link.address)
        assert link.call("camera.set_view_angle", {"angle_deg": 30.0})[0] == {"angle_deg": 30.0}
        with pytest.raises(SimLinkError, match=r"view angle 80.0 deg is off the hinge: allowed -70..70"):
            link.call("camera.set_view_angle", {"angle_deg": 80.0})
        assert link.call("camera.view_angle")[0]["angle_deg"] == 30.0
        state = link.call("rig.plate", {"inserted": True, "origin_mm": [0.0, 25.0, 0.0]})[0]
        assert state["inserted"] and state["origin_mm"] == [0.0, 25.0, 0.0]
        settings = CameraSettings(50.0, 1e-3, 640, 400, 12, 4, trigger_source="software")
        camera = open_camera(live.camera, clock=model.clock)
        try:
            path = tmp_path / "calibration.h5"
            for kind, target in (("calibration", path), ("unforced", tmp_path / "flame.h5")):
                camera.configure(settings)
                camera.arm()
                camera.trigger()
                camera.wait_recorded(timeout_s=5.0)
                with RunWriter(target, kind, view_angle_deg=30.0) as run:
                    run.create_frames(settings.rows, settings.cols, settings.bit_depth)
                    run.set_attrs("camera", **camera_run_attrs(settings, live))
                    camera.download(run.append_frames, chunk_frames=2)
                link.call("rig.plate", {"inserted": False})
                model.frame_source.flame_lit = lambda: True  # the image source is under test, not the burner
                model.frame_source.lit_at = None  # so is its record of when the flame burned
        finally:
            camera.close()
    cal = calibrate_run(path, PLATE, STATE.placement)
    assert len(cal.observations[0].dots) >= 30 and cal.report.rms_px < 0.3
    with open_run(path) as f_plate, open_run(tmp_path / "flame.h5") as f_flame:
        plate_frames, flame_frames = f_plate["camera/frames"][:], f_flame["camera/frames"][:]
    assert plate_frames.shape == flame_frames.shape == (4, 400, 640)
    assert np.abs(plate_frames.mean(axis=0) - flame_frames.mean(axis=0)).mean() > 100
    assert flame_frames.max() > 1000  # the flame, seen from 30 degrees


def test_camera_stand_checks_the_hinge_and_the_plate_placement():
    stand = CameraStand(RIG, -70.0)
    assert stand.view_angle_deg == -70.0 and not stand.plate.inserted
    with pytest.raises(ValueError, match=r"view angle nan deg is off the hinge"):
        stand.set_view_angle(float("nan"))
    moved = stand.set_plate(origin_mm=(0.0, 20.0, -15.0))  # one step of a traverse, still out
    assert moved.placement.origin_mm == (0.0, 20.0, -15.0) and not moved.inserted
    assert stand.set_plate(True).placement == moved.placement  # inserting keeps the placement
    with pytest.raises(ValueError, match="plate origin_mm"):
        stand.set_plate(origin_mm=(0.0, 1.0))
