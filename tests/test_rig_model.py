"""The rig model's physics: valve dynamics, watchdog relay, combustion."""

from __future__ import annotations

import math

import pytest

from foundation.clock import ManualClock, ScaledClock
from sim.rig_model import SimRig


@pytest.fixture
def model(sim_rig):
    return SimRig(sim_rig, ManualClock())


def test_first_order_valve_reaches_setpoint(model):
    air = model.flows["air1"]
    air.set_setpoint(model.now(), 300.0)
    model.clock.advance(air.tau_s)
    model.advance()
    assert air.flow_slpm == pytest.approx(300.0 * (1 - math.exp(-1)), rel=1e-9)
    model.clock.advance(20 * air.tau_s)
    assert model.air_slpm() == pytest.approx(300.0, rel=1e-6)


def test_hold_closed_and_position(model):
    air = model.flows["air1"]
    air.set_setpoint(model.now(), 200.0)
    model.clock.advance(5.0)
    air.set_hold(model.now(), "position")
    air.set_setpoint(model.now(), 50.0)
    model.clock.advance(5.0)
    model.advance()
    assert air.flow_slpm == pytest.approx(200.0, rel=1e-3)
    air.set_hold(model.now(), "closed")
    model.clock.advance(5.0)
    model.advance()
    assert air.flow_slpm == pytest.approx(0.0, abs=0.1)


def test_the_relays_watchdog_is_real_time_on_a_fast_clock(sim_rig):
    """At x10 a heartbeat gap of half the watchdog's real time (five watchdogs of simulated time) holds
    the relay; a gap beyond the watchdog's real time drops it (times here are the rig clock's)."""
    model = SimRig(sim_rig, ScaledClock(10.0))
    watchdog_s = sim_rig.solenoid.watchdog_timeout_s
    relay = model.relay
    relay.write(0.0, True)
    relay.write(1.0, False)
    assert relay.is_open(10.0 * 0.5 * watchdog_s)
    relay.write(10.0 * 0.5 * watchdog_s, True)
    assert relay.is_open(10.0 * 1.4 * watchdog_s) and relay.dropouts == 0
    assert not relay.is_open(10.0 * 1.6 * watchdog_s) and relay.dropouts == 1


def test_fuel_flows_only_through_an_energised_relay(model):
    fuel = model.flows["fuel"]
    fuel.set_setpoint(model.now(), 25.0)
    model.clock.advance(5.0)
    assert model.fuel_slpm() == pytest.approx(0.0, abs=1e-9)
    for _ in range(50):  # a 0.1 s heartbeat for 5 s
        model.write_heartbeat(True)
        model.clock.advance(0.05)
        model.write_heartbeat(False)
        model.clock.advance(0.05)
    assert model.solenoid_open() and model.fuel_slpm() == pytest.approx(25.0, rel=1e-3)
    model.clock.advance(model.relay.timeout_s + 0.01)  # heartbeat stops
    assert not model.solenoid_open() and model.relay.dropouts == 1
    assert model.fuel_slpm() == 0.0  # the solenoid is in the fuel line: no lag


def test_closed_solenoid_cuts_the_fuel_at_the_drop_out_not_through_the_valve_lag(model):
    fuel = model.flows["fuel"]
    fuel.tau_s = 1.0  # a slow controller valve: its lag would take seconds
    fuel.set_setpoint(model.now(), 20.0)
    for _ in range(100):
        model.write_heartbeat(True)
        model.clock.advance(0.05)
        model.write_heartbeat(False)
        model.clock.advance(0.05)
    assert model.fuel_slpm() == pytest.approx(20.0, rel=1e-3)
    last_edge = model.relay.last_rising_s
    total_before = fuel.totalizer_sl
    model.clock.advance(5.0)  # no heartbeat: the relay dropped out at last_edge + timeout
    assert model.fuel_slpm() == 0.0
    dropout = last_edge + model.relay.timeout_s
    assert model.relay.closed_since(model.now()) == pytest.approx(dropout)
    # the totalizer counts the fuel that flowed until the drop-out (the setpoint never changed), no more
    flowed_sl = 20.0 * (dropout - (model.now() - 5.0)) / 60.0
    assert fuel.totalizer_sl - total_before == pytest.approx(flowed_sl, rel=1e-3)
    fuel.set_setpoint(model.now(), 0.0)  # once opened again the flow starts from zero
    model.write_heartbeat(True)
    model.clock.advance(0.05)
    assert 0.0 <= model.fuel_slpm() < 1e-9


def test_combustion_figures_and_flame(model):
    for name, flow in {"air1": 313.5, "air2": 62.7}.items():
        model.flows[name].set_setpoint(model.now(), flow)
    model.clock.advance(10.0)
    assert not model.ignite()  # no fuel
    model.flows["fuel"].flow_slpm = 24.96  # as if the solenoid were open
    model.flows["fuel"].supply_closed_since = None
    model.flows["fuel"].set_setpoint(model.now(), 24.96)
    assert model.phi() == pytest.approx(0.95, rel=0.01)
    assert model.bulk_velocity_m_s() == pytest.approx(18.0, rel=0.01)
    assert model.ignite() and model.flame_lit
    model.flows["fuel"].set_setpoint(model.now(), 0.0)
    model.clock.advance(10.0)
    assert not model.flame_lit
