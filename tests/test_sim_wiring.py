"""The simulated rig as one coupled model on real endpoints: TGA1244 on a pty, DAQ and camera on the link.

Everything here goes through the drivers (``instruments/``) and the wire-level emulators (``sim/``):
``ctc tune-forcing`` end to end, a second process serving the rig, the DAQ-triggered camera
recording with its exposure pulses, the flame heating the acoustics.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from acquisition.instrument_snapshot import read_snapshot
from acquisition.pressure_recorder import DaqPressureRecorder
from acquisition.protocols import PressureRecorder
from analysis.frame_times import frame_times, gate_centres
from analysis.modes import analyse_mode
from ctc.cli.main import main
from ctc.cli.tune import apply_hot, forcing_devices
from foundation.clock import real_margin_s
from foundation.config import default_sim_rig, default_sim_rig_path, load_rig
from foundation.config.writer import dump_toml
from foundation.runfile import RunWriter, open_run
from instruments.camera import CameraSettings, open_camera
from instruments.camera.sync import camera_run_attrs
from instruments.daq import open_daq
from instruments.kulite import KuliteChain
from instruments.protocols import ForcingOutput
from instruments.solenoid import FuelSolenoid
from instruments.tga1244 import TGA1244
from sim.frame_sources import IntensifierNoise
from sim.serve import serving

ROOT = Path(__file__).resolve().parents[1]


def run_cli(capsys, *argv: str) -> tuple[int, dict]:
    code = main(list(argv))
    return code, json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_tune_forcing_sim_over_the_wire_converges_and_writes_files(tmp_path, capsys):
    run_file = tmp_path / "tuning" / "forcing.h5"
    code, report = run_cli(
        capsys,
        "tune-forcing",
        "--sim",
        "--target-sr",
        "1",
        "--amplitude-pa",
        "400",
        "--run-file",
        str(run_file),
    )
    assert code == 0, report
    assert report["converged"] is True
    assert abs(report["spin_ratio"] - 1.0) <= 0.03
    assert abs(report["amplitude_pa"] - 400.0) <= 0.05 * 400.0
    assert report["iterations"] <= 10
    assert report["max_amplitude_vpp"] == 2.0  # the driver verified the load and unit
    with open_run(run_file) as f:
        assert f.attrs["kind"] == "tuning"
        assert len(f["forcing/steps/spin_ratio"]) == report["iterations"]
        assert bool(f["forcing"].attrs["converged"])
        snapshot = read_snapshot(f.attrs)
    assert snapshot["devices"]["fgen"]["identity"]["verified"]["load_and_amplitude_unit"] is True
    assert snapshot["devices"]["daq"]["identity"]["simulated"] is True
    setting = Path(report["setting_file"])
    assert setting.exists() and "cold" in setting.read_text()


def test_tune_forcing_unreachable_target_reports_not_converged(tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    rig.write_text(
        default_sim_rig_path().read_text().replace("max_amplitude_vpp = 2.0", "max_amplitude_vpp = 0.5"),
        encoding="utf-8",
    )
    code, report = run_cli(
        capsys,
        "tune-forcing",
        "--rig",
        str(rig),
        "--target-sr",
        "1",
        "--amplitude-pa",
        "900",
        "--run-file",
        str(tmp_path / "un.h5"),
    )
    assert code == 1
    assert report["converged"] is False
    assert report["amplitude_pa"] < 900 * 0.5  # the drive is held at the 0.5 Vpp limit
    assert all(ch["amplitude_vpp"] <= 0.5 for ch in report["channels"].values())
    assert "limit" in report["reason"]


def test_tune_forcing_hot_sets_the_simulated_chamber_hot(tmp_path, capsys):
    """``--hot`` on the embedded rig starts it with ``sim.chamber_hot`` (hot acoustics) and re-tunes."""
    rig = default_sim_rig()
    assert apply_hot(rig, True).sim.chamber_hot is True and apply_hot(rig, False).sim.chamber_hot is False
    run_file = tmp_path / "hot.h5"
    code, report = run_cli(
        capsys,
        "tune-forcing",
        "--sim",
        "--hot",
        "--target-sr",
        "1",
        "--amplitude-pa",
        "400",
        "--run-file",
        str(run_file),
    )
    assert code == 0 and report["converged"]
    assert abs(report["spin_ratio"] - 1.0) <= 0.03 and report["iterations"] <= 10
    assert 'condition = "hot"' in Path(report["setting_file"]).read_text()
    with open_run(run_file) as f:
        assert "hot = true" in f.attrs["run_toml"]


def _amplitude_pa(daq, chain, rate_hz):
    pressure, rate = DaqPressureRecorder(daq, chain, rate_hz).record(0.2)
    return analyse_mode(pressure, chain.azimuths_deg, rate, freq_hz=955.0).amplitude_pa


def test_served_rig_from_another_process(tmp_path, capsys):
    """``ctc sim serve`` in a subprocess; ``ctc fgen`` and the DAQ, then ``ctc tune-forcing --rig``."""
    live_path = tmp_path / "live.toml"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    server = subprocess.Popen(
        [sys.executable, "-m", "ctc", "sim", "serve", "--write-rig", str(live_path), "--duration-s", "120"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        served = json.loads(server.stdout.readline())
        assert served["fgen"].startswith("ASRL/dev/pts/")
        live = load_rig(live_path)
        assert live.daq.endpoint == served["daq"] and live.camera.endpoint.startswith("tcp://127.0.0.1:")
        chain = KuliteChain(live.sensors)
        daq = open_daq(live.daq)
        try:
            quiet = _amplitude_pa(daq, chain, live.daq.sample_rate_hz)
            code, fgen = run_cli(
                capsys, "fgen", "--rig", str(live_path), "set", "--channel", "1", "--freq-hz", "955",
                "--amplitude-vpp", "1.0", "--on",
            )  # fmt: skip
            assert code == 0 and fgen["verified"]
            driven = _amplitude_pa(daq, chain, live.daq.sample_rate_hz)
            code, _ = run_cli(capsys, "fgen", "--rig", str(live_path), "off")
            assert code == 0
            off = _amplitude_pa(daq, chain, live.daq.sample_rate_hz)
        finally:
            daq.close()
        # one speaker at 1 Vpp: ~150 Pa per wave x its response error; noise alone is ~8 Pa RMS
        assert quiet < 30 and off < 30
        assert driven > 5 * quiet and driven > 60
        code, report = run_cli(
            capsys, "tune-forcing", "--rig", str(live_path), "--target-sr", "-0.5", "--amplitude-pa", "300",
            "--run-file", str(tmp_path / "rig.h5"),
        )  # fmt: skip
        assert code == 0 and report["converged"]
        assert abs(report["spin_ratio"] + 0.5) <= 0.03 and report["iterations"] <= 10
    finally:
        server.terminate()
        server.wait(timeout=10)
    assert server.returncode == 0


def test_daq_triggered_recording_exposure_pulses_give_the_frame_times(tmp_path):
    rig = default_sim_rig()
    with serving(rig) as services:
        live, camera_sim, daq_sim = services.rig, services.devices["camera"], services.devices["daq"]
        settings = CameraSettings(
            frame_rate_hz=10000, shutter_s=5e-5, cols=256, rows=256, bit_depth=12, frame_count=120
        )
        camera = open_camera(live.camera, clock=services.model.clock)
        daq = open_daq(live.daq)
        try:
            camera.configure(settings)
            camera.arm()
            channels = [live.daq.exposure_channel, *KuliteChain(live.sensors).channels]
            n = int(0.02 * live.daq.sample_rate_hz)
            timing = daq.configure(
                channels, live.daq.sample_rate_hz, samples_per_channel=n, start_trigger=live.daq.start_trigger
            )
            daq.start()
            daq.pulse("ctr0", high_time_s=1e-4, terminal=live.daq.start_trigger)
            volts = daq.read(n, timeout_s=10.0)
            camera.wait_recorded(timeout_s=5.0)
            path = tmp_path / "forced.h5"
            with RunWriter(path, "forced", view_angle_deg=0.0) as run:
                run.write_dataset("daq/exposure_v", volts[0], "V")
                run.set_attrs("daq", **timing.as_attrs())
                run.create_frames(settings.rows, settings.cols, settings.bit_depth)
                run.set_attrs("camera", **camera_run_attrs(settings, live))
                camera.download(run.append_frames, chunk_frames=50)
        finally:
            camera.close()
            daq.close()
        trigger_s = daq_sim.status()["trigger_time_s"]
        truth = camera_sim.frame_centre_times_s() - trigger_s
    centres, _ = gate_centres(volts[0])
    assert centres.size == settings.frame_count
    times, flags = frame_times(path)
    assert times.size == settings.frame_count and not flags.any()
    assert np.max(np.abs(times - truth)) < 1.0 / timing.sample_rate_hz


def test_flame_lit_through_the_daq_heartbeat_makes_the_acoustics_hot():
    rig = default_sim_rig()
    with serving(rig) as services:
        model, live = services.model, services.rig
        assert model.acoustics.hot is False
        daq = open_daq(live.daq)
        solenoid = FuelSolenoid(daq.digital_line(live.solenoid.line), live.solenoid.heartbeat_period_s)
        try:
            solenoid.open()
            t = model.now()
            model.flows["air1"].set_setpoint(t, 100.0)
            model.flows["fuel"].set_setpoint(t, 7.0)  # phi ~ 1 for ethylene
            model.clock.sleep(1.0)
            assert model.solenoid_open() and model.fuel_slpm() > 6.5
            assert model.ignite()
            model.advance()  # sub-models follow at the next evaluation (any DAQ read does it first)
            assert model.acoustics.hot is True
            frames = model.frame_source(np.array([model.now()]), (64, 64))
            assert frames.max() > 500  # the flame shows once lit
            solenoid.close()
            model.clock.sleep(
                real_margin_s(model.clock, live.solenoid.watchdog_timeout_s) + 1.0
            )  # relay drops out, the fuel line empties, the flame goes out
            assert not model.flame_lit  # (reading the state advances the rig)
            assert model.acoustics.hot is False
        finally:
            solenoid.close()
            daq.close()


def test_chamber_hot_option_and_served_hot_refusal(tmp_path, capsys):
    rig = default_sim_rig()
    rig.sim.chamber_hot = True
    with serving(rig) as services:
        assert services.model.acoustics.hot is True and not services.model.flame_lit
    with serving(default_sim_rig()) as services:  # served cold: --hot from outside is refused
        live = tmp_path / "live.toml"
        live.write_text(dump_toml(services.rig.model_dump(mode="json", exclude_none=True)))
        code = main(
            ["tune-forcing", "--rig", str(live), "--hot", "--target-sr", "1", "--amplitude-pa", "400"]
        )
    assert code == 2
    assert "chamber_hot" in capsys.readouterr().err


def test_frames_follow_the_acoustic_phase_when_forced():
    rig = default_sim_rig()
    with serving(rig) as services:
        model, live = services.model, services.rig
        model.frame_source.flame_lit = lambda: True  # the image source is under test, not the burner
        model.frame_source.lit_at = None  # so is its record of when the flame burned
        unforced = model.frame_source(np.array([0.0, 0.25e-3, 0.5e-3]), (48, 64)).astype(float)
        with TGA1244.open(live.fgen) as fgen:
            fgen.lock_phases()
            for ch, phase in ((1, 0.0), (3, 180.0)):
                fgen.set_channel(ch, freq_hz=955.0, amplitude_vpp=1.0, phase_deg=phase, output=True)
            time.sleep(0.05)
            period = 1 / 955.0
            t = model.now() + period * np.r_[np.arange(8) / 8, 1.0]
            dark = IntensifierNoise().dark_counts
            forced = (model.frame_source(t, (48, 64)).astype(float) - dark).sum(axis=(1, 2))
            fgen.outputs_off()
    assert unforced.shape == (3, 48, 64) and forced.shape == (9,)
    # unforced: the same mean flame (shot noise only); forced: the heat release swings over the cycle
    # (2 x 0.3 modulation x cos 0.4 = 55 % peak to peak) and one cycle later it is back
    assert abs(unforced[0].sum() - unforced[1].sum()) < 0.02 * unforced[0].sum()
    swing = (forced[:8].max() - forced[:8].min()) / forced[:8].mean()
    assert 0.4 < swing < 0.7
    assert abs(forced[8] - forced[0]) < 0.1 * (forced[:8].max() - forced[:8].min())


def test_unverified_generator_caps_the_tuning_at_the_conservative_limit(tmp_path, capsys):
    """A unit that does not answer the read-backs keeps the drive at ``unverified_amplitude_vpp``."""
    text = (ROOT / "foundation" / "data" / "sim_rig.toml").read_text()
    rig_file = tmp_path / "rig.toml"
    rig_file.write_text(
        text.replace('load = "high"\n', 'load = "high"\n\n[fgen.commands]\nreadback = false\n')
    )
    code, report = run_cli(
        capsys, "tune-forcing", "--rig", str(rig_file), "--target-sr", "1", "--amplitude-pa", "400",
        "--probe-vpp", "0.25", "--run-file", str(tmp_path / "capped.h5"),
    )  # fmt: skip
    assert report["max_amplitude_vpp"] == 0.5
    assert all(ch["amplitude_vpp"] <= 0.5 for ch in report["channels"].values())
    assert code == 1 and report["converged"] is False  # 400 Pa needs more than 0.5 Vpp per channel


def test_driver_and_recorder_fit_the_tuning_protocols():
    with serving(default_sim_rig()) as services, forcing_devices(services.rig) as (output, recorder):
        assert isinstance(output, ForcingOutput) and isinstance(recorder, PressureRecorder)
        assert output.locked and services.devices["tga1244"].outputs()[2].locked
        assert recorder.sensor_angles_deg == [0.0, 120.0, 240.0]
