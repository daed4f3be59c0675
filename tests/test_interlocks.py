"""Every interlock trips the emergency stop with its reason, on the wire-level simulated rig (faults
injected in the emulators and the rig model): the solenoid closes and the fuel MFC is told zero (and
reads back zero) within 0.5 s of simulated time, and the air is left on to purge.

"Off" is the physical fuel flow of the rig model: the fuel MFC's valve follows its zero setpoint within
about 0.1 s, and the solenoid cuts the fuel to exactly zero when its relay drops out
(``tests/test_rig_model.py``), a watchdog time after the last heartbeat edge, whatever the fuel MFC
does. The heartbeat and the watchdog are real time at any clock speed (``docs/safety.md``)."""

from __future__ import annotations

import pytest
from sequencer_support import fast_rig, sim_bench, wait_until, write_plan

from acquisition.interlocks import CommunicationWindow, InterlockMonitor
from acquisition.plan import load_plan
from acquisition.procedures import start_up
from acquisition.session import EmergencyStopped
from foundation.clock import ManualClock, real_margin_s
from instruments.mfc import MFCReading

BUS = "alicat:sim://alicat"


@pytest.fixture(scope="module")
def bench():
    # a slow clock: the 0.5 s limits are 125 ms of real time for the monitor and the stop
    with sim_bench(fast_rig(clock_speed=4.0, hot_run_max_s=20.0)) as b:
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


def air_mfc_late(bench, s):
    # answers every poll, but 0.35 s late (the reply timeout is 0.5 s): no poll "fails" outright
    bench.device(BUS).inject("A", "slow", count=None, slow_reply_s=0.35)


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
    # last: replies still in flight on the bus after this fault is cleared can confuse a next case
    (air_mfc_late, "communication", "lost communication with mfc.air1"),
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
    watchdog_s = bench.watchdog_s
    wait_until(bench, lambda: not model.solenoid_open(), watchdog_s + 1.0)
    dropout_s = model.relay.closed_since(model.now())
    assert dropout_s - report.trip_time_s <= watchdog_s + real_margin_s(
        bench.clock, bench.rig.solenoid.heartbeat_period_s
    )
    assert model.fuel_slpm() == 0.0 and model.flows["fuel"].flow_slpm == 0.0
    wait_until(bench, lambda: model.air_slpm() > 50.0, 3.0)  # air left on to purge
    assert not model.flame_lit


def test_failures_spread_over_a_shared_bus_trip_the_bus_check(sim_rig):
    """One failed poll per round, never the same unit twice in a row (a sick bus): no unit reaches
    3 failures in a row, but the bus had a failed poll in 3 of its last rounds."""
    window = CommunicationWindow(sim_rig, ["air1", "air2", "fuel"])
    assert window.record({"air1": "timeout"}) is None
    assert window.record({"air2": "wrong reply"}) is None
    reason = window.record({"fuel": "timeout"})
    assert reason is not None and reason.startswith("lost communication on the bus sim://alicat")
    assert "3 of its last 3 rounds" in reason


def test_failures_between_good_polls_add_up_in_the_window(sim_rig):
    """A unit failing every other poll never fails 3 in a row; the sliding window still trips on it."""
    window = CommunicationWindow(sim_rig, ["air1"])  # alone: no bus check
    outcomes = [window.record({"air1": "late"} if i % 2 == 0 else {}) for i in range(5)]
    assert outcomes[:4] == [None] * 4
    assert outcomes[4] is not None and "mfc.air1: 3 of its last 5 polls failed or came late" in outcomes[4]


def _reading(flow_slpm: float) -> MFCReading:
    return MFCReading(
        "A", 14.7, 25.0, flow_slpm, flow_slpm, None, "Air", frozenset(), units={"mass_flow": "SLPM"}
    )


def test_two_readings_seconds_apart_do_not_trip_the_deviation_rule(sim_rig):
    """A monitor held up by a busy machine sees one off reading, then the next one 4.6 s later: that is
    not a deviation lasting 4.6 s (a false trip of a rehearsal sitting); three polls in a row are."""
    clock = ManualClock()
    trips: list[str] = []
    monitor = InterlockMonitor(sim_rig, {}, clock, trips.append)
    monitor.expect({"air2": 60.0})
    readings = {"air2": _reading(50.0)}
    assert monitor._apply_rules(clock.now(), readings) is None
    clock.advance(4.6)
    assert monitor._apply_rules(clock.now(), readings) is None and trips == []
    clock.advance(0.1)
    trip = monitor._apply_rules(clock.now(), readings)
    assert trip is not None and trip.kind == "deviation" and "mfc.air2 reads 50.00 SLPM" in trips[0]
