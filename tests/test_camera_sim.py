"""The simulated-camera backend driven over simlink against sim/camera_server.py, into a run file."""

from __future__ import annotations

import numpy as np
import pytest

from foundation.clock import ManualClock
from foundation.runfile import RunWriter, open_run
from foundation.simlink import SimLinkClient, SimLinkServer
from instruments.camera.errors import CameraError, CameraSettingsError, CameraTimeoutError
from instruments.camera.settings import CameraSettings
from instruments.camera.simulated import SimulatedCamera, parse_endpoint
from sim.camera_server import SimCamera, serve_camera

SETTINGS = CameraSettings(
    frame_rate_hz=10000,
    shutter_s=1 / 20000,
    cols=256,
    rows=256,
    bit_depth=12,
    frame_count=40,
    trigger_mode="start",
    trigger_source="software",
)


def clock_source(times_s: np.ndarray) -> np.ndarray:
    """Frames whose pixels encode the exposure-centre time in microseconds (mod 4096)."""
    stamp = np.rint(np.asarray(times_s) * 1e6).astype(np.int64) % 4096
    return np.broadcast_to(stamp[:, None, None], (len(stamp), 256, 256)).astype(np.uint16)


@pytest.fixture(scope="module")
def server():
    server = SimLinkServer().start()
    yield server
    server.close()


@pytest.fixture
def rig(server):
    clock = ManualClock(start_s=100.0)
    sim = SimCamera(clock, clock_source, trigger_delay_s=2e-6)
    serve_camera(server, sim)  # a fresh camera behind the same link for every test
    host, port = server.address
    camera = SimulatedCamera.connect(f"tcp://{host}:{port}", clock=clock)
    yield clock, sim, camera, server
    camera.close()


def test_record_and_stream_into_run_file(rig, tmp_path):
    clock, sim, camera, server = rig
    camera.configure(SETTINGS)
    camera.arm()
    assert camera.status() == "RECREADY"
    camera.trigger()
    info = camera.wait_recorded(timeout_s=1.0)
    assert info.recorded_frames == 40
    assert clock.now() >= 100.0 + 40 / 10000
    chunks = []
    with RunWriter(tmp_path / "run.h5", "unforced", view_angle_deg=0.0) as writer:
        writer.create_frames(256, 256, 12)
        writer.set_attrs("camera", **SETTINGS.as_attrs())

        def sink(frames):
            chunks.append(len(frames))
            writer.append_frames(frames)

        assert camera.download(sink, chunk_frames=16) == 40
    assert chunks == [16, 16, 8]
    with open_run(tmp_path / "run.h5") as f:
        stamps = f["camera/frames"][:, 0, 0]
        assert f["camera"].attrs["frame_rate_hz"] == 10000
    centres = 100.0 + 2e-6 + np.arange(40) / 10000 + 1 / 40000
    assert stamps.tolist() == (np.rint(centres * 1e6).astype(np.int64) % 4096).tolist()


def test_dropped_slots_leave_gaps_in_exposures(rig):
    clock, sim, camera, server = rig
    sim.drop_slots([5, 6, 20])
    camera.configure(SETTINGS)
    camera.arm()
    camera.trigger()
    camera.wait_recorded(timeout_s=1.0)
    starts, gate_s = sim.exposures()
    assert len(starts) == 40 and gate_s == pytest.approx(5e-5)
    slots = np.rint((starts - starts[0]) * 10000).astype(int)
    assert 5 not in slots and 6 not in slots and 20 not in slots and slots[-1] == 42
    # the exposure pulses reach the simulated DAQ over simlink too
    client = SimLinkClient(*server.address)
    result, payload = client.call("camera.exposures")
    client.close()
    assert result["count"] == 40 and np.frombuffer(payload, "<f8").tolist() == starts.tolist()


def test_settings_refused_against_camera_lists(rig):
    _, _, camera, _ = rig
    bad = CameraSettings(**{**SETTINGS.__dict__, "trigger_mode": "end"})
    with pytest.raises(CameraSettingsError, match="trigger_mode = 'end'"):
        camera.configure(bad)
    bad = CameraSettings(**{**SETTINGS.__dict__, "cols": 300})
    with pytest.raises(CameraSettingsError, match=r"resolution = \(300, 256\)"):
        camera.configure(bad)


def test_server_errors_become_camera_errors(rig):
    _, _, camera, _ = rig
    with pytest.raises(CameraError, match="PDC error 12"):
        camera._call("camera.set_status", {"status": "PLAYBACK"})


def test_no_trigger_times_out(rig):
    _, _, camera, _ = rig
    camera.configure(CameraSettings(**{**SETTINGS.__dict__, "trigger_source": "external"}))
    camera.arm()
    with pytest.raises(CameraTimeoutError, match="no trigger arrived"):
        camera.wait_recorded(timeout_s=0.05)


def test_external_trigger_at_a_given_time(rig):
    clock, sim, camera, server = rig
    camera.configure(CameraSettings(**{**SETTINGS.__dict__, "trigger_source": "external"}))
    camera.arm()
    sim.trigger(time_s=100.5)  # the DAQ's counter pulse, on the simulated clock
    clock.advance(1.0)
    camera.wait_recorded(timeout_s=1.0)
    frames = []
    camera.download(frames.append)
    expected = np.rint((100.5 + 2e-6 + 1 / 40000) * 1e6).astype(np.int64) % 4096
    assert int(frames[0][0, 0, 0]) == expected


def test_stop_ends_a_recording_and_keeps_the_frames_exposed(rig):
    clock, sim, camera, server = rig
    camera.configure(CameraSettings(**{**SETTINGS.__dict__, "frame_count": 1000}))  # 0.1 s recording
    camera.arm()
    camera.trigger()
    clock.advance(0.00203)  # 21 exposures begun, 20 of them over (50 us gates)
    assert camera.status() == "REC"
    camera.stop()
    assert camera.status() == "LIVE" and sim.status() == "LIVE"
    starts, _ = sim.exposures()
    assert len(starts) == 20  # the exposure pulses end with the recording
    clock.advance(1.0)
    assert len(sim.exposures()[0]) == 20
    sim.set_status("PLAYBACK")
    assert sim.frame_info()["recorded"] == 20
    # an armed camera stops waiting for its trigger: a later edge starts nothing
    sim.set_status("LIVE")
    camera.arm()
    camera.stop()
    sim.trigger()
    assert camera.status() == "LIVE" and len(sim.exposures()[0]) == 0


def test_endpoint_parsing():
    assert parse_endpoint("tcp://127.0.0.1:5005") == ("127.0.0.1", 5005)
    with pytest.raises(CameraError, match="expected tcp://HOST:PORT"):
        parse_endpoint("sim://camera")


def test_open_camera_by_config(sim_rig):
    from instruments.camera import open_camera
    from sim.camera_server import start_sim_camera

    clock = ManualClock()
    server, sim, endpoint = start_sim_camera(clock)
    try:
        camera = open_camera(sim_rig.camera, clock=clock, endpoint=endpoint)
        assert camera.device_lists().max_bit_depth == 12
        camera.close()
        with pytest.raises(CameraError, match="expected tcp://HOST:PORT"):
            open_camera(sim_rig.camera, clock=clock)  # sim://camera must be resolved by the CLI
        sim_rig.camera.backend = "photron"
        with pytest.raises(CameraError, match="PDC SDK"):
            open_camera(sim_rig.camera)
    finally:
        server.close()


def test_camera_master_trigger_starts_the_daq(sim_rig):
    """``sync_master = "camera"``: the camera's trigger output fires the DAQ's start trigger."""
    from foundation.clock import ScaledClock
    from sim.serve import serving

    rig = sim_rig.model_copy(update={"camera": sim_rig.camera.model_copy(update={"sync_master": "camera"})})
    with serving(rig, ScaledClock(10.0)) as services:
        daq, camera = services.devices["daq"], services.devices["camera"]
        daq.configure(["ai0"], 51200.0, 512, rig.daq.start_trigger)
        daq.start()
        assert daq.status()["trigger_time_s"] is None  # armed, waiting for its trigger
        client = SimLinkClient(*services.link.address)
        client.call("camera.trigger", {"time_s": 12.5})
        client.close()
        assert daq.status()["trigger_time_s"] == 12.5 and camera.on_trigger == daq.fire_trigger
