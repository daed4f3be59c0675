"""Every interlock trips the emergency stop with its reason, and the fuel is off within 0.5 s of
simulated time, on the wire-level simulated rig (faults injected in the emulators and the rig model).

"Off" is the physical fuel flow of the rig model: the solenoid cuts it to exactly zero when its relay
drops out (``tests/test_rig_model.py``), a watchdog time after the last heartbeat edge; the bench's
relay has a 0.4 s watchdog, so that happens within 0.5 s of any trip whatever the fuel MFC does."""

from __future__ import annotations

import pytest
from sequencer_support import fast_rig, sim_bench, wait_until, write_plan

from acquisition.plan import load_plan
from acquisition.procedures import start_up
from acquisition.session import EmergencyStopped

BUS = "alicat:sim://alicat"


@pytest.fixture(scope="module")
def bench():
    # a slow clock: the 0.4 s watchdog is 100 ms of real time for the heartbeat on a loaded machine
    with sim_bench(fast_rig(clock_speed=4.0, watchdog_timeout_s=0.4, hot_run_max_s=10.0)) as b:
        yield b


def low_air(bench, s):
    with bench.model.lock:
        bench.model.flows["air1"].set_setpoint(bench.model.now(), 80.0)  # the air MFC misbehaves


def lean_mixture(bench, s):
    # a wrong mixture commanded (flows at their setpoints, so only the mixture rule can see it)
    s.monitor.expect({"fuel": 11.0})
    s.devices.mfcs["fuel"].set_flow_slpm(11.0)


def air_off_setpoint(bench, s):
    bench.model.flows["air2"].max_flow_fraction = 0.3  # air2 cannot reach its setpoint


def fuel_mfc_silent(bench, s):
    bench.device(BUS).inject("C", "silence", count=None)


def air_mfc_garbage(bench, s):
    bench.device(BUS).inject("A", "garbled", count=None)


def overlong_hot_run(bench, s):
    pass  # the flame simply burns past safety.hot_run_max_s


def broken_check(bench, s):
    def fail(time_s, readings):
        raise OSError("run log disk full")

    s.monitor.on_readings = fail


CASES = [
    (low_air, "air", "below the minimum"),
    (lean_mixture, "phi", "equivalence ratio"),
    (air_off_setpoint, "deviation", "mfc.air2 reads"),
    (fuel_mfc_silent, "communication", "lost communication with mfc.fuel"),
    (air_mfc_garbage, "communication", "lost communication with mfc.air1"),
    (overlong_hot_run, "hot_run", "hot-run limit"),
    (broken_check, "exception", "run log disk full"),
]


@pytest.mark.parametrize(("fault", "kind", "reason"), CASES, ids=[c[1] + ":" + c[0].__name__ for c in CASES])
def test_interlock_trips_and_fuel_is_off_within_half_a_second(bench, tmp_path, fault, kind, reason):
    plan = load_plan(write_plan(tmp_path, [0.0]))
    s = bench.acquisition(plan, tmp_path).new_session()
    model = bench.model
    try:
        start_up(s)
        fault(bench, s)
        with pytest.raises(EmergencyStopped, match=reason):
            s.wait(30.0)
    finally:
        bench.device(BUS).clear_faults()
        for flow in model.flows.values():
            flow.max_flow_fraction = 1.25
        s.monitor.close()
    trip = s.monitor.tripped
    assert trip is not None and trip.kind == kind and reason in trip.reason
    report = s.estop.report
    assert report is not None and report.reason.startswith(f"interlock {kind}")
    closed = report.step("fuel solenoid closed")
    assert closed.ok and closed.time_s - report.trip_time_s <= 0.5
    zero = report.step("fuel fuel setpoint zero")
    if kind == "communication" and "mfc.fuel" in reason:
        assert not zero.ok  # the silent fuel MFC cannot be told; the solenoid has shut the fuel
    else:
        assert zero.ok and zero.time_s - report.trip_time_s <= 0.5
        assert model.flows["fuel"].setpoint_slpm == 0.0
    # the heartbeat stops at once (at most one more edge): the relay drops out its watchdog time later,
    # and from that moment no fuel flows (the solenoid is in the fuel line)
    wait_until(bench, lambda: not model.solenoid_open(), 1.0)
    dropout_s = model.relay.closed_since(model.now())
    assert dropout_s - report.trip_time_s <= 0.5
    assert model.fuel_slpm() == 0.0 and model.flows["fuel"].flow_slpm == 0.0
    wait_until(bench, lambda: model.air_slpm() > 50.0, 3.0)  # air left on to purge
    assert not model.flame_lit
