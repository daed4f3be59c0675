"""The sync plan and the camera/intensifier attributes recorded with a run."""

from __future__ import annotations

import pytest

from foundation.config.camera import Capabilities
from foundation.runfile import RunWriter, open_run
from instruments.camera.errors import CameraSettingsError
from instruments.camera.settings import CameraSettings, check_capabilities
from instruments.camera.sync import camera_run_attrs, sync_plan

FORCED = CameraSettings(
    frame_rate_hz=10000, shutter_s=5e-5, cols=640, rows=400, bit_depth=12, frame_count=20000
)


def test_daq_master_plan(sim_rig):
    plan = sync_plan(sim_rig)
    assert plan.master == "daq" and plan.camera_trigger_source == "external"
    assert plan.camera_start_out_port is None
    assert plan.steps[0].startswith("arm the camera") and "counter" in plan.steps[-1]


def test_camera_master_plan(sim_rig):
    sim_rig.camera.sync_master = "camera"
    plan = sync_plan(sim_rig)
    assert plan.camera_trigger_source == "software" and plan.camera_start_out_port == 2
    assert plan.steps[0].startswith("start the DAQ")


def test_intensifier_and_sync_recorded_with_the_run(sim_rig, tmp_path):
    with RunWriter(tmp_path / "forced.h5", "forced", view_angle_deg=0.0) as run:
        run.create_frames(400, 640, 12)
        run.set_attrs("camera", **camera_run_attrs(FORCED, sim_rig))
    with open_run(tmp_path / "forced.h5") as f:
        attrs = f["camera"].attrs
        assert attrs["intensifier_gain_percent"] == 70.0
        assert attrs["intensifier_gate_width_s"] == pytest.approx(5e-5)  # gated by the exposure pulse
        assert attrs["sync_master"] == "daq" and attrs["sync_daq_exposure_channel"] == "ai3"
        assert attrs["frame_rate_hz"] == 10000 and attrs["trigger_time_s"] == 0.0


def test_capability_table_checks_before_connecting(sim_rig):
    caps: Capabilities = sim_rig.camera.capabilities
    check_capabilities(FORCED, caps)
    cases = [
        ({"frame_rate_hz": 7000}, "frame_rate_hz = 7000"),
        ({"shutter_s": 2e-4}, r"shutter_s = 0.0002 .*1e-06..0.0001 s"),
        ({"cols": 600}, r"resolution = \(600, 400\)"),
        ({"bit_depth": 16}, "bit_depth = 16"),
        ({"frame_count": 30000}, "frame_count = 30000 .*1..21000"),
    ]
    for change, message in cases:
        with pytest.raises(CameraSettingsError, match=message):
            check_capabilities(CameraSettings(**{**FORCED.__dict__, **change}), caps)
