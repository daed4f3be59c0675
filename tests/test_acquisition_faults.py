"""Faults injected while a view records, on the wire-level simulated rig: an MFC stops answering, an
MFC replies garbage, the air cannot reach its setpoint, the DAQ overruns, the camera drops frames, the
forcing overdrives the chamber. Finished runs stay complete; the current one is aborted with the reason."""

from __future__ import annotations

import h5py
import pytest
from sequencer_support import PLAN_TOML, fast_rig, sim_bench, wait_until, write_plan

import ctc
from acquisition.forcing_setting import ChannelSetting, ForcingSetting, apply_setting, save_setting
from acquisition.instrument_snapshot import read_snapshot
from acquisition.plan import load_plan
from acquisition.pressure_recorder import DaqPressureRecorder, peak_amplitude_pa
from foundation.errors import CtcError
from foundation.layout import CampaignLayout
from foundation.runfile import inspect_run, open_run, partial_path
from instruments.kulite import KuliteChain

BUS = "alicat:sim://alicat"


@pytest.fixture(scope="module")
def bench():
    with sim_bench(fast_rig()) as b:
        yield b


def run_view(bench, tmp_path, hook=None, acq=None):
    plan = load_plan(write_plan(tmp_path, [-30.0]))
    acquisition = bench.acquisition(plan, tmp_path, **({"on_step": hook} if hook else {}))
    if acq is not None:
        acq.append(acquisition)
    return acquisition, acquisition.run_view(plan.views[0])


def at_step(name, action):
    def hook(step):
        if step == name:
            action()

    return hook


def fault_until_trip(bench, name, action):
    """At step ``name``: inject the fault, then hold the sequence until the interlocks trip on it (so the
    trip lands in the run being recorded, whatever the wire timeouts cost in real time)."""
    acq: list = []

    def hook(step):
        if step == name:
            action()
            wait_until(bench, lambda: acq[0].session.estop.tripped, 60.0)

    return hook, acq


def assert_safe(bench):
    model = bench.model
    wait_until(
        bench,
        lambda: not model.solenoid_open() and model.fuel_slpm() < 0.25 and model.air_slpm() > 50,
        bench.watchdog_s + 5.0,  # the relay drops out a watchdog of real time after the last edge
    )


def aborted_reason(tmp_path, kind=None):
    """The abort reason of the one aborted run (of ``kind`` if given); every earlier run is complete."""
    layout = CampaignLayout(tmp_path)
    order = ["calibration", "unforced", "forced"]
    states = {k: layout.run_state(-30.0, k) for k in order}
    aborted = [k for k, state in states.items() if state == "aborted"]
    assert len(aborted) == 1, states
    if kind is not None:
        assert aborted == [kind], states
    before = order[: order.index(aborted[0])]
    assert all(states[k] == "complete" for k in before), states
    for k in before:
        with open_run(layout.run_path(-30.0, k)) as f:
            assert f["camera/frames"].shape[0] > 0
    attrs = inspect_run(partial_path(layout.run_path(-30.0, aborted[0]))).attrs
    assert read_snapshot(attrs)["devices"]["camera"]["identity"]["simulated"] is True  # written at open
    return attrs["abort_reason"]


@pytest.fixture(autouse=True)
def clean(bench):
    yield
    bench.device(BUS).clear_faults()
    bench.device("camera").drop_slots([])
    for flow in bench.model.flows.values():
        flow.max_flow_fraction = 1.25


def test_a_clean_view_records_every_run_complete(bench, tmp_path):
    _, result = run_view(bench, tmp_path)
    assert result.runs == {"calibration": "complete", "unforced": "complete", "forced": "complete"}
    layout = CampaignLayout(tmp_path)
    with open_run(layout.run_path(-30.0, "forced")) as f:
        assert f["camera/frames"].shape == (100, 256, 256)
        assert (
            f["daq/pressure_pa"].shape[1] == 3
            and f["daq/exposure_v"].shape[0] == f["daq/pressure_pa"].shape[0]
        )
        assert f["camera"].attrs["dropped_frames"] == 0
        snapshot = read_snapshot(f.attrs)
        assert f["camera/timing"].attrs["source"] == "exposure_pulses"
        assert f["forcing"].attrs["enabled"] and f["forcing/amplitude_vpp"].shape == (4,)
        # tuned with the flame lit, to the plan's target (SR 1, 400 Pa)
        forcing = f["forcing"].attrs
        assert (
            forcing["condition"] == "hot"
            and forcing["source"] == "tuned hot (tuning/setting_view_-030.0.toml)"
        )
        assert forcing["converged"] and abs(forcing["spin_ratio"] - 1.0) <= 0.03
        assert f["mfc/fuel"].shape[0] > 0 and f["mfc/fuel"][:, 1].max() > 20.0
    assert inspect_run(layout.tuning_dir / "hot_view_-030.0.h5").status == "complete"
    devices = snapshot["devices"]
    assert snapshot["package_version"] == ctc.__version__
    assert set(devices) >= {"mfc.air1", "mfc.air2", "mfc.fuel", "camera", "daq", "fgen", "solenoid"}
    air = devices["mfc.air1"]["identity"]
    assert air["ve"].startswith("A ") and air["model"].startswith("MC-") and air["verified"]["kind_from"]
    fgen = devices["fgen"]["identity"]
    assert fgen["idn"] and "load_and_amplitude_unit" in fgen["verified"]
    assert fgen["channels"]["1"]["freq_hz"] is not None  # the forcing in force when the run opened
    log = layout.log_path.read_text() if layout.log_path.exists() else ""
    assert log == ""  # the campaign log belongs to the CLI; the library logs through logging


@pytest.mark.parametrize(
    ("step", "unit", "fault", "name", "kind"),
    [
        ("unforced: record", "C", "silence", "fuel", "unforced"),
        ("forced: record", "B", "garbled", "air2", "forced"),
    ],
    ids=["mfc-stops-answering", "mfc-replies-garbage"],
)
def test_mfc_fault_mid_run(bench, tmp_path, step, unit, fault, name, kind):
    hook, acq = fault_until_trip(bench, step, lambda: bench.device(BUS).inject(unit, fault, count=None))
    with pytest.raises(CtcError, match=f"lost communication with mfc.{name}"):
        run_view(bench, tmp_path, hook, acq=acq)
    assert f"lost communication with mfc.{name}" in aborted_reason(tmp_path, kind)
    bench.device(BUS).clear_faults()
    assert_safe(bench)


def test_air_cannot_reach_its_setpoint(bench, tmp_path):
    edge = bench.model.relay.last_rising_s

    def sticky_air():
        bench.model.flows["air1"].max_flow_fraction = 0.3

    with pytest.raises(CtcError, match="air did not reach its setpoint"):
        run_view(bench, tmp_path, at_step("air on", sticky_air))
    layout = CampaignLayout(tmp_path)
    assert layout.run_state(-30.0, "calibration") == "complete"
    assert layout.run_state(-30.0, "unforced") == "missing"
    assert bench.model.relay.last_rising_s == edge and not bench.model.solenoid_open()  # fuel never opened


def test_daq_overrun(bench, tmp_path):
    hook = at_step("forced: record", bench.device("daq").inject_fifo_overflow)
    with pytest.raises(CtcError, match="FIFO overflow"):
        run_view(bench, tmp_path, hook)
    assert "DaqOverrunError" in aborted_reason(tmp_path, "forced")
    assert_safe(bench)


def test_camera_drops_frames_and_the_file_says_so(bench, tmp_path):
    hook = at_step("forced: configure the camera", lambda: bench.device("camera").drop_slots([5, 17]))
    _, result = run_view(bench, tmp_path, hook)
    assert result.runs["forced"] == "complete"
    with h5py.File(CampaignLayout(tmp_path).run_path(-30.0, "forced")) as f:
        assert f["camera/frames"].shape[0] == 100
        assert f["camera"].attrs["dropped_frames"] == 2
        assert list(f["camera/timing"].attrs["dropped_slots"]) == [5, 17]
        levels = [x.decode() for x in f["events/level"][...]]
        messages = [x.decode() for x in f["events/message"][...]]
        assert any(
            level == "warning" and "2 dropped slots" in m for level, m in zip(levels, messages, strict=True)
        )


def test_pressure_above_the_limit_trips_during_the_hot_tuning(tmp_path):
    # the target (400 Pa) is above the limit: a tuning record overdrives the chamber before the run
    with sim_bench(fast_rig(max_pressure_amplitude_pa=250.0)) as bench:
        with pytest.raises(CtcError, match="pressure amplitude"):
            run_view(bench, tmp_path)
        layout = CampaignLayout(tmp_path)
        assert layout.run_state(-30.0, "unforced") == "complete"
        assert layout.run_state(-30.0, "forced") == "missing"
        tuning = inspect_run(partial_path(layout.tuning_dir / "hot_view_-030.0.h5"))
        assert tuning.status == "aborted" and "above the limit 250 Pa" in tuning.attrs["abort_reason"]
        assert not any(o.output_on for o in bench.device("tga1244").outputs().values())  # forcing off
        assert_safe(bench)


def test_pressure_above_the_limit_trips_during_the_forced_run(tmp_path):
    loud = saved_setting(2.0)  # every channel at the 2 Vpp limit: far above the 150 Pa limit
    save_setting(tmp_path / "loud.toml", loud)
    plan = load_plan(write_plan(tmp_path, [-30.0], 'setting = "loud.toml"\nretune_hot = false\n'))
    with sim_bench(fast_rig(max_pressure_amplitude_pa=150.0)) as bench:
        with pytest.raises(CtcError, match="pressure amplitude") as info:
            bench.acquisition(plan, tmp_path).run_view(plan.views[0])
        # the error is the trip, whatever the recording thread was doing when the stop closed its file
        assert str(info.value).startswith("emergency stop: ") and "already closed" not in str(info.value)
        assert "above the limit 150 Pa" in aborted_reason(tmp_path, "forced")
        assert not any(o.output_on for o in bench.device("tga1244").outputs().values())
        assert_safe(bench)


def saved_setting(vpp: float, spin_ratio: float = 0.9) -> ForcingSetting:
    return ForcingSetting(
        freq_hz=955.0,
        target_sr=1.0,
        target_amplitude_pa=400.0,
        spin_ratio=spin_ratio,
        amplitude_pa=390.0,
        converged=True,
        condition="cold",
        channels=[
            ChannelSetting(channel=c, amplitude_vpp=vpp, phase_deg=p)
            for c, p in zip((1, 2, 3, 4), (0.0, 90.0, 180.0, -90.0), strict=True)
        ],
    )


def test_pressure_recorder_feeds_the_interlock_and_reads_the_driven_field(bench):
    amplitudes: list[float] = []
    rig = bench.rig
    recorder = DaqPressureRecorder(
        bench.devices.daq,
        KuliteChain(rig.sensors),
        51200.0,
        range_v=rig.daq.range_v,
        on_amplitude=amplitudes.append,
    )
    assert recorder.sensor_angles_deg == [0.0, 120.0, 240.0]
    quiet, _ = recorder.record(0.05)
    apply_setting(bench.devices.forcing, saved_setting(1.0))
    try:
        pressure, rate = recorder.record(0.05)
    finally:
        bench.devices.forcing.outputs_off()
    assert rate == 51200.0 and pressure.shape == (round(0.05 * rate), 3)
    assert amplitudes == [peak_amplitude_pa(quiet), peak_amplitude_pa(pressure)]
    assert amplitudes[1] > 10 * amplitudes[0]  # the forcing drives the chamber, well above the noise


def test_every_run_kind_with_its_prompts_in_order(bench, tmp_path):
    text = PLAN_TOML.format(views="{angle_deg = 20.0}").replace("images = 3", "images = 3\nrepeat = true")
    text += "[dark]\nenabled = true\nframes = 3\n[background]\nenabled = true\nframes = 3\n"
    (tmp_path / "campaign.toml").write_text(text, encoding="utf-8")
    plan = load_plan(tmp_path / "campaign.toml")
    operator = bench.operator()
    result = bench.acquisition(plan, tmp_path, prompter=operator).run_view(plan.views[0])
    assert set(result.runs.values()) == {"complete"} and len(result.runs) == 6
    assert operator.asked == [
        "move the camera to 20 deg and lock the hinge",
        "insert the calibration plate",
        "remove the plate and insert it again with the repositioning device",
        "remove the plate",
        "cap the lens",
        "uncap the lens",
        "confirm the flame is lit",
    ]
    with open_run(CampaignLayout(tmp_path).run_path(20.0, "dark")) as f:
        assert f["camera/frames"].shape == (3, 256, 256) and "daq/pressure_pa" not in f


def test_forced_run_with_a_saved_setting_and_no_retune(bench, tmp_path):
    save_setting(tmp_path / "cold.toml", saved_setting(0.6))
    # the plan text ends in its [forced] table: these keys go there
    plan = load_plan(write_plan(tmp_path, [-30.0], 'setting = "cold.toml"\nretune_hot = false\n'))
    result = bench.acquisition(plan, tmp_path).run_view(plan.views[0])
    assert result.runs["forced"] == "complete"
    with open_run(CampaignLayout(tmp_path).run_path(-30.0, "forced")) as f:
        assert f["forcing"].attrs["source"] == f"saved setting {tmp_path / 'cold.toml'}"
        assert list(f["forcing/amplitude_vpp"][...]) == [0.6] * 4
        assert list(f["forcing/phase_deg"][...]) == [0.0, 90.0, 180.0, -90.0]
        assert f["forcing"].attrs["spin_ratio"] == 0.9 and f["forcing"].attrs["condition"] == "cold"
    assert not (CampaignLayout(tmp_path).tuning_dir / "hot_view_-030.0.h5").exists()  # not re-tuned
    assert not any(o.output_on for o in bench.device("tga1244").outputs().values())


def test_saved_cold_setting_is_re_tuned_hot_to_its_own_target(bench, tmp_path):
    cold = saved_setting(0.6).model_copy(update={"target_sr": 0.5, "target_amplitude_pa": 300.0})
    save_setting(tmp_path / "cold.toml", cold)
    text = PLAN_TOML.format(views='{angle_deg = 10.0, runs = ["forced"]}') + 'setting = "cold.toml"\n'
    (tmp_path / "campaign.toml").write_text(text, encoding="utf-8")
    plan = load_plan(tmp_path / "campaign.toml")
    result = bench.acquisition(plan, tmp_path).run_view(plan.views[0])
    assert result.runs == {"forced": "complete"}
    layout = CampaignLayout(tmp_path)
    with open_run(layout.run_path(10.0, "forced")) as f:
        forcing = f["forcing"].attrs
        assert forcing["condition"] == "hot" and forcing["converged"]
        assert forcing["target_sr"] == 0.5 and forcing["target_amplitude_pa"] == 300.0
        assert abs(forcing["spin_ratio"] - 0.5) <= 0.03 and abs(forcing["amplitude_pa"] - 300.0) <= 15.0
    with open_run(layout.tuning_dir / "hot_view_+010.0.h5") as f:
        assert f["forcing"].attrs["target_sr"] == 0.5 and f.attrs["view_angle_deg"] == 10.0
