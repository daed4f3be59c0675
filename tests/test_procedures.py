"""Rig procedures on the wire-level simulated rig: start-up, ignition timeout, cool-down break, shutdown,
the emergency stop's order and its robustness to a failing step."""

from __future__ import annotations

import pytest
from sequencer_support import fast_rig, sim_bench, wait_until, write_plan

from acquisition.plan import load_plan
from acquisition.procedures import (
    IgnitionError,
    ensure_hot_time,
    extinguish,
    guard_hot_time,
    shutdown,
    start_up,
)
from acquisition.session import EmergencyStopped
from instruments.camera.settings import CameraSettings

LONG_RECORDING = CameraSettings(
    frame_rate_hz=100,
    shutter_s=1 / 250,
    cols=256,
    rows=256,
    bit_depth=12,
    frame_count=1000,
    trigger_mode="start",
    trigger_source="software",
)


class ScriptedOperator:
    """An operator who answers prompts from a script (default: the prompt's default)."""

    def __init__(self, answers: dict[str, bool] | None = None, delay_s: float = 0.0, clock=None) -> None:
        self.answers = answers or {}
        self.delay_s = delay_s
        self.clock = clock
        self.asked: list[str] = []

    def ask(self, message: str, *, default: bool = True) -> bool:
        self.asked.append(message)
        if self.delay_s:
            self.clock.sleep(self.delay_s)
        return self.answers.get(message, default)


@pytest.fixture(scope="module")
def bench():
    with sim_bench(fast_rig(hot_run_max_s=8.0)) as b:
        yield b


def session(bench, tmp_path, **options):
    plan = load_plan(write_plan(tmp_path, [0.0]))
    acq = bench.acquisition(plan, tmp_path, **options)
    return acq.new_session()


def test_start_up_lights_the_flame_and_shutdown_ends_with_everything_off(bench, tmp_path):
    s = session(bench, tmp_path)
    model = bench.model
    try:
        start_up(s)
        assert model.flame_lit and model.solenoid_open()
        assert model.air_slpm() == pytest.approx(s.setpoints.air_slpm, rel=0.05)
        assert s.steps[:3] == ["air on", "fuel on", "ignite"]
        shutdown(s)
    finally:
        s.monitor.close()
    assert s.steps[-3:] == ["extinguish", "cool down", "air off"]
    assert model.flows["fuel"].setpoint_slpm == 0.0
    wait_until(bench, lambda: not model.solenoid_open() and model.air_slpm() < 1.0, bench.watchdog_s + 1.0)
    assert not model.flame_lit and s.estop.report is None


def test_air_is_verified_before_fuel_flows(bench, tmp_path):
    s = session(bench, tmp_path)
    edge = bench.model.relay.last_rising_s
    bench.model.flows["air1"].max_flow_fraction = 0.3  # the air MFC cannot reach its setpoint
    try:
        with pytest.raises(Exception, match="air did not reach its setpoint"):
            start_up(s)
    finally:
        bench.model.flows["air1"].max_flow_fraction = 1.25
        s.monitor.close()
    assert "fuel on" not in s.steps
    assert bench.model.relay.last_rising_s == edge and not bench.model.solenoid_open()  # never opened
    assert bench.model.fuel_slpm() < 1e-6


def test_flame_not_confirmed_in_time_shuts_the_fuel(bench, tmp_path):
    # the operator answers after the 5 s timeout: the interlocks' ignition timer, started when the
    # solenoid opened, trips the stop while the prompt is still open
    operator = ScriptedOperator(delay_s=6.0, clock=bench.clock)
    steps: dict[str, float] = {}
    s = session(bench, tmp_path, prompter=operator, on_step=lambda n: steps.setdefault(n, bench.clock.now()))
    try:
        with pytest.raises(EmergencyStopped, match="interlock ignition: no confirmed flame"):
            start_up(s)
    finally:
        s.monitor.close()
    assert "confirm the flame is lit" in operator.asked
    # timed from the solenoid opening, and before the operator's late answer (how soon after 5 s the
    # monitor's thread notices depends on the machine's load, on the scaled clock most of all)
    assert 5.0 < s.monitor.tripped.time_s - steps["fuel on"] < 6.0
    assert s.estop.report.step("fuel solenoid closed").ok
    assert bench.model.flows["fuel"].setpoint_slpm == 0.0
    wait_until(bench, lambda: not bench.model.solenoid_open(), bench.watchdog_s + 1.0)
    assert bench.model.air_slpm() >= 0.99 * bench.rig.safety.purge_air_slpm  # air kept on, at purge


def test_operator_saying_no_to_the_flame_shuts_the_fuel(bench, tmp_path):
    s = session(bench, tmp_path, prompter=ScriptedOperator({"confirm the flame is lit": False}))
    try:
        with pytest.raises(IgnitionError, match="did not confirm"):
            start_up(s)
    finally:
        s.monitor.close()
    assert bench.model.flows["fuel"].setpoint_slpm == 0.0


def test_hot_run_limit_forces_a_cool_down_break_with_air_on(bench, tmp_path):
    s = session(bench, tmp_path)
    try:
        start_up(s)
        s.wait(4.0)
        ensure_hot_time(s, 5.0)  # 4 + 5 > 8 s: break first
        assert s.steps[-5:] == ["extinguish", "cool down", "air on", "fuel on", "ignite"]
        assert s.monitor.hot_elapsed_s() < 1.0
        ensure_hot_time(s, 5.0)  # now it fits
        assert s.steps[-1] == "ignite"
        extinguish(s)
    finally:
        s.monitor.close()


def test_flame_put_out_near_the_limit_and_hot_time_counted_until_a_cool_down(bench, tmp_path):
    s = session(bench, tmp_path)  # hot_run_max_s = 8, guard margin 5 s
    try:
        start_up(s)
        s.wait(3.5)
        guard_hot_time(s)  # what a long download does near the limit
        assert s.steps[-1] == "extinguish" and not bench.model.flame_lit
        paused = s.monitor.hot_elapsed_s()
        assert 3.4 < paused < 5.0
        ensure_hot_time(s, 1.0)  # fits: lit again without a break
        assert s.steps[-3:] == ["air on", "fuel on", "ignite"] and "cool down" not in s.steps
        ensure_hot_time(s, 6.0)  # the earlier flame still counts: break first
        assert s.steps[-5:] == ["extinguish", "cool down", "air on", "fuel on", "ignite"]
        assert s.monitor.hot_elapsed_s() < 1.0
        extinguish(s)
    finally:
        s.monitor.close()


def test_emergency_stop_order_and_a_failing_step_does_not_block_the_others(tmp_path):
    with sim_bench() as bench:
        _emergency_stop_order(bench, tmp_path)


def _emergency_stop_order(bench, tmp_path):
    s = session(bench, tmp_path)
    fgen = bench.device("tga1244")
    try:
        start_up(s)
        aborted: list[str] = []
        s.estop.abort_run = aborted.append
        camera = s.devices.camera
        camera.configure(LONG_RECORDING)
        camera.arm()
        camera.trigger()  # a 10 s recording is running when the stop comes
        fgen.close()  # the generator's link dies: its step fails, the later ones still run
        report = s.estop("test stop")
        with pytest.raises(EmergencyStopped, match="test stop"):
            s.checkpoint()
    finally:
        s.monitor.close()
    names = [step.name for step in report.steps]
    assert names[0] == "fuel solenoid closed" and names[1] == "fuel fuel setpoint zero"
    assert names[2] == "forcing outputs off" and not report.step("forcing outputs off").ok
    assert names[3].startswith("air air1 at purge") and names[4].startswith("air air2 at purge")
    assert names[5] == "camera recording stopped" and report.step("camera recording stopped").ok
    sim_camera = bench.device("camera")
    exposed = len(sim_camera.exposures()[0])
    assert sim_camera.status() == "LIVE" and 0 < exposed < 1000
    bench.clock.sleep(0.5)
    assert len(sim_camera.exposures()[0]) == exposed  # the recording ended with the stop
    assert names[6] == "run file closed as aborted" and report.step("run file closed as aborted").ok
    assert aborted == ["emergency stop: test stop"]
    # the fuel setpoint is zeroed within 0.5 s of real time (the clock may run faster than real time)
    assert (report.steps[1].time_s - report.trip_time_s) / bench.clock.speed <= 0.5
    assert bench.model.flows["fuel"].setpoint_slpm == 0.0
    wait_until(bench, lambda: not bench.model.solenoid_open(), bench.watchdog_s + 1.0)
    wait_until(bench, lambda: abs(bench.model.air_slpm() - 100.0) < 5.0)  # air left on at purge
    assert s.estop("again") is report  # idempotent
