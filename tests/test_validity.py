"""The validity gate: pure rules (with and without a flame-monitor record), the simulated camera keeping
its frames after the flame is put out, a hot run whose flame goes out closed invalid and recorded again,
the simulated operator as the hands of an interactive rehearsal."""

from __future__ import annotations

import io
import json

import h5py
import numpy as np
import pytest
from sequencer_support import fast_rig, sim_bench, write_plan

from acquisition.forcing_setting import ChannelSetting, ForcingSetting, save_setting
from acquisition.plan import load_plan
from acquisition.procedures import extinguish, start_up
from acquisition.prompts import ConsolePrompter
from acquisition.validity import ValidityLimits, flame_signal_counts, judge_calibration_run, judge_hot_run
from foundation.layout import CampaignLayout
from foundation.runfile import partial_path
from foundation.simlink import SimLinkClient
from instruments.camera.settings import CameraSettings
from sim.operator import SimulatedOperator

GOOD = {
    "frame_signal_counts": np.full(10, 1200.0),
    "requested_frames": 10,
    "frames_without_pulse": 0,
    "pressure_samples": 5000,
    "expected_pressure_samples": 5000,
    "pressure_peak_v": 0.2,
    "range_v": 10.0,
}


@pytest.mark.parametrize("flame_samples", [None, [(0.0, True), (0.1, True), (0.2, True)]])
def test_a_good_hot_run_is_valid_with_or_without_a_flame_monitor_record(flame_samples):
    verdict = judge_hot_run(**GOOD, flame_samples=flame_samples)
    assert verdict.valid and verdict.flameless_frames == 0


def test_each_hot_run_rule_gives_its_reason():
    dark_tail = np.r_[np.full(6, 1200.0), np.full(4, 7.0)]  # the flame went out after 6 frames
    cases = {
        "4 of 10 frames carry no flame signal (first: frame 6": {"frame_signal_counts": dark_tail},
        "9 frames held, 10 requested": {"frame_signal_counts": np.full(9, 1200.0)},
        "2 frames are not explained by the exposure pulses": {"frames_without_pulse": 2},
        "no pressure record": {"pressure_samples": None},
        "pressure record holds 4000 samples, 5000 expected": {"pressure_samples": 4000},
        "pressure clipped: 10.000 V": {"pressure_peak_v": 10.0},
    }
    for reason, change in cases.items():
        verdict = judge_hot_run(**{**GOOD, **change}, flame_samples=None)
        assert not verdict.valid and any(r.startswith(reason) for r in verdict.reasons), (reason, verdict)
    assert (
        judge_hot_run(**{**GOOD, "frame_signal_counts": dark_tail}, flame_samples=None).flameless_frames == 4
    )


def test_the_flame_monitor_log_and_the_background_level_count():
    out = judge_hot_run(**GOOD, flame_samples=[(0.0, True), (0.1, False), (0.2, False)])
    assert out.reasons == ("the flame monitor saw no flame in 2 of 3 samples (first at t = 0.10 s)",)
    assert judge_hot_run(**GOOD, flame_samples=[]).reasons == (
        "the flame monitor has no samples over the run",
    )
    # a bright background (defects, glow) raises the bar: the same frames are then flameless
    assert judge_hot_run(**GOOD, flame_samples=None, background_signal_counts=1100.0).flameless_frames == 10
    relaxed = ValidityLimits(max_flameless_frames=4)
    dark_tail = np.r_[np.full(6, 1200.0), np.full(4, 7.0)]
    assert judge_hot_run(
        **{**GOOD, "frame_signal_counts": dark_tail}, flame_samples=None, limits=relaxed
    ).valid


def test_calibration_needs_the_plate_seen():
    assert judge_calibration_run(120).valid
    assert judge_calibration_run(0).reasons == (
        "calibration plate not seen: 0 dots found in the mean image, at least 10 needed",
    )


def test_flame_signal_ignores_the_dark_level_and_sees_a_small_flame():
    rng = np.random.default_rng(0)
    dark = rng.normal(40.0, 3.0, (3, 64, 64))
    flame = dark.copy()
    flame[:, 20:40, 28:36] += 900.0  # a flame over 4 % of the frame
    assert np.all(flame_signal_counts(dark + 500.0) < 20)  # a higher dark offset is no flame
    assert np.all(flame_signal_counts(flame) > 800)


@pytest.fixture(scope="module")
def bench():
    with sim_bench(fast_rig()) as b:
        yield b


def test_frames_downloaded_after_the_extinguish_keep_the_flame(bench, tmp_path):
    """At the hot-run limit the flame is put out while frames download: they were taken lit."""
    plan = load_plan(write_plan(tmp_path, [0.0]))
    s = bench.acquisition(plan, tmp_path).new_session()
    camera = bench.devices.camera
    settings = CameraSettings(frame_rate_hz=100, shutter_s=1 / 250, cols=256, rows=256, bit_depth=12,
                              frame_count=6, trigger_mode="start", trigger_source="software")  # fmt: skip
    try:
        start_up(s)
        camera.configure(settings)
        camera.arm()
        camera.trigger()
        camera.wait_recorded(timeout_s=10.0)
        extinguish(s)
        assert not bench.model.flame_lit
        got: list[np.ndarray] = []
        camera.download(got.append, chunk_frames=3)
    finally:
        s.monitor.close()
    signal = flame_signal_counts(np.concatenate(got))
    assert signal.shape == (6,) and np.all(signal > ValidityLimits().flame_margin_counts)


def test_a_hot_run_whose_flame_goes_out_is_invalid_and_recorded_again(bench, tmp_path, monkeypatch):
    """The flame goes out while the unforced run records, unseen by a flame monitor that cannot tell at
    that moment (as the pressure detector while the DAQ does not record: no samples, no trip): the run is closed invalid with its
    reasons, the fuel is shut off, the operator is told and asked to record it again; the rig is started
    up again and the second recording is complete; the invalid file is kept aside."""
    save_setting(tmp_path / "cold.toml", ForcingSetting(
        freq_hz=955.0, target_sr=1.0, target_amplitude_pa=400.0, spin_ratio=0.9, amplitude_pa=390.0, converged=True,
        condition="cold", channels=[ChannelSetting(channel=k, amplitude_vpp=0.6, phase_deg=0.0) for k in (1, 2, 3, 4)],
    ))  # fmt: skip
    plan_path = write_plan(
        tmp_path, [0.0], 'setting = "cold.toml"\nretune_hot = false\n'
    )  # a forced run follows
    plan_path.write_text(
        plan_path.read_text().replace("{angle_deg = 0.0}", '{angle_deg = 0.0, runs = ["unforced", "forced"]}')
    )
    plan = load_plan(plan_path)
    model = bench.model
    records = []

    blind: list[bool] = []
    sensor = bench.devices.flame.target
    seen = sensor.flame_lit
    monkeypatch.setattr(sensor, "flame_lit", lambda: None if blind else seen())

    def hook(step):
        if step == "extinguish":
            blind.clear()  # the monitor sees again from the shut-down on
        if step == "unforced: record":
            records.append(step)
            if len(records) == 1:
                blind.append(True)
                with model.lock:
                    model.combustion.lit = False  # blown out, fuel still flowing

    operator = bench.operator()
    acquisition = bench.acquisition(plan, tmp_path, prompter=operator, on_step=hook)
    result = acquisition.run_view(plan.views[0])
    assert (
        len(records) == 2
        and result.runs == {"unforced": "complete", "forced": "complete"}
        and result.invalid == {}
    )
    steps = acquisition.session.steps
    first = steps.index("unforced: record")
    between = steps[first : steps.index("unforced: record", first + 1)]
    assert (
        between.index("extinguish") < between.index("fuel on") < between.index("ignite")
    )  # fuel off, then lit again
    told = [m for m in operator.asked if "INVALID" in m]
    assert (
        len(told) == 1
        and "unforced run of view +0 is INVALID" in told[0]
        and told[0].endswith("record it again")
    )
    kept = list((tmp_path / "view_+000.0").glob("unforced.invalid-*.h5"))
    assert len(kept) == 1
    with h5py.File(kept[0], "r") as f:
        assert f.attrs["status"] == "invalid"
        reasons = json.loads(f.attrs["invalid_reasons"])
        assert any("carry no flame signal" in r for r in reasons)
        assert f["validity"].attrs["flameless_frames"] == 10
    with h5py.File(CampaignLayout(tmp_path).run_path(0.0, "unforced"), "r") as f:
        assert f["validity"].attrs["valid"] and f["validity"].attrs["flameless_frames"] == 0


def test_an_operator_who_declines_leaves_the_run_invalid_for_a_resume(bench, tmp_path):
    plan_path = write_plan(tmp_path, [0.0])
    plan_path.write_text(
        plan_path.read_text().replace("{angle_deg = 0.0}", '{angle_deg = 0.0, runs = ["calibration"]}')
    )
    plan = load_plan(plan_path)

    class NoPlate:  # confirms every prompt but never inserts the plate, declines the second recording
        asked: list[str] = []

        def ask(self, message, *, default=True):
            self.asked.append(message)
            return "record it again" not in message

    operator = NoPlate()
    result = bench.acquisition(plan, tmp_path, prompter=operator).run_view(plan.views[0])
    assert result.runs == {"calibration": "invalid"}
    assert result.invalid["calibration"][0].startswith("calibration plate not seen: 0 dots")
    assert partial_path(CampaignLayout(tmp_path).run_path(0.0, "calibration")).exists()
    again = bench.acquisition(plan, tmp_path).run_view(plan.views[0])  # a resume, the plate inserted
    assert again.runs == {"calibration": "complete"} and len(again.set_aside) == 1


def test_answering_a_hands_prompt_at_the_console_makes_the_simulated_operator_do_it(bench):
    link = SimLinkClient(*bench.services.link.address)
    answers = ConsolePrompter(io.StringIO("\nn\ny\n"), io.StringIO())
    operator = SimulatedOperator(link, answers)
    try:
        assert operator.ask("insert the calibration plate") is True  # Enter
        assert bench.model.camera_stand.plate.inserted
        assert operator.ask("move the camera to -30 deg and lock the hinge") is False  # "n": not done
        assert bench.model.camera_stand.view_angle_deg != -30.0
        assert operator.ask("remove the plate") is True
        assert not bench.model.camera_stand.plate.inserted
    finally:
        link.close()
