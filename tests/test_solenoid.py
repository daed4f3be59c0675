"""The fuel solenoid's heartbeat and the simulated relay's watchdog, also across a killed process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from foundation.clock import SystemClock
from foundation.config import RigConfig
from foundation.config.loader import validate
from instruments.digital import DigitalLineError, SimLinkDigitalLine
from instruments.solenoid import FuelSolenoid
from sim.serve import running_sim_rig

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def live(sim_rig):
    """The default simulated rig in real time (clock speed 1, watchdog 1.5 s, heartbeat 0.1 s)."""
    data = sim_rig.model_dump(mode="json", exclude_none=True)
    data["sim"]["clock_speed"] = 1.0
    with running_sim_rig(validate(RigConfig, data, "<real-time rig>"), SystemClock()) as (rig, model):
        yield rig, model


def _wait(predicate, timeout_s: float) -> float:
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout_s:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(0.005)
    return time.monotonic() - start


def test_heartbeat_holds_the_relay_and_close_drops_it(live):
    rig, model = live
    line = SimLinkDigitalLine.connect(rig.sim.link, rig.solenoid.line)
    solenoid = FuelSolenoid(line, rig.solenoid.heartbeat_period_s)
    assert not model.solenoid_open()
    solenoid.open()
    _wait(model.solenoid_open, 0.5)
    time.sleep(1.5 * rig.solenoid.watchdog_timeout_s)  # longer than the watchdog: the heartbeat holds it
    assert model.solenoid_open() and model.relay.dropouts == 0 and solenoid.is_open
    solenoid.close()
    assert not solenoid.is_open
    elapsed = _wait(lambda: not model.solenoid_open(), rig.solenoid.watchdog_timeout_s + 1.0)
    assert elapsed <= rig.solenoid.watchdog_timeout_s + 0.05
    line.close()


def test_close_works_after_the_heartbeat_died(live):
    rig, model = live
    line = SimLinkDigitalLine.connect(rig.sim.link, rig.solenoid.line)
    solenoid = FuelSolenoid(line, rig.solenoid.heartbeat_period_s)
    solenoid.open()
    _wait(model.solenoid_open, 0.5)
    line.client.close()  # the link breaks under the heartbeat thread
    _wait(lambda: not solenoid.is_open, 1.0)
    assert isinstance(solenoid.fault, DigitalLineError)
    solenoid.close()  # must not raise although the line is gone
    _wait(lambda: not model.solenoid_open(), rig.solenoid.watchdog_timeout_s + 1.0)


def test_open_returns_with_the_relay_energised_so_the_fuel_is_set_after_the_opening(live):
    """The sequencer sets the fuel right after ``open()``: the first edge must be on the wire by then."""
    rig, model = live
    line = SimLinkDigitalLine.connect(rig.sim.link, rig.solenoid.line)
    solenoid = FuelSolenoid(line, rig.solenoid.heartbeat_period_s)
    for _ in range(2):  # each round waits out the relay's watchdog
        solenoid.open()
        assert model.solenoid_open()  # no wait: the relay saw the rising edge before open() returned
        solenoid.close()
        _wait(lambda: not model.solenoid_open(), rig.solenoid.watchdog_timeout_s + 1.0)
    line.close()


def test_open_on_a_line_that_cannot_be_written_raises_and_leaves_it_closed(live):
    rig, model = live
    line = SimLinkDigitalLine.connect(rig.sim.link, "Dev9/port0/line7")  # no such line on the rig
    solenoid = FuelSolenoid(line, rig.solenoid.heartbeat_period_s)
    with pytest.raises(DigitalLineError, match="no digital line"):
        solenoid.open()
    assert not solenoid.is_open and not model.solenoid_open()
    solenoid.close()
    line.close()


def test_wrong_line_name_is_an_error(live):
    rig, _ = live
    line = SimLinkDigitalLine.connect(rig.sim.link, "Dev9/port0/line7")
    with pytest.raises(DigitalLineError, match="no digital line"):
        line.write(True)
    line.close()


CHILD = """
import sys, time
from instruments.digital import SimLinkDigitalLine
from instruments.solenoid import FuelSolenoid
line = SimLinkDigitalLine.connect(sys.argv[1], sys.argv[2])
solenoid = FuelSolenoid(line, float(sys.argv[3]))
solenoid.open()
print("open", flush=True)
time.sleep(60)
"""


def test_a_killed_process_closes_the_fuel(live):
    rig, model = live
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, rig.sim.link, rig.solenoid.line, str(rig.solenoid.heartbeat_period_s)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout.readline().strip() == "open"
        _wait(model.solenoid_open, 1.0)
        time.sleep(0.3)
        assert model.solenoid_open()
        os.kill(child.pid, signal.SIGKILL)
        killed = time.monotonic()
        child.wait(5.0)
        _wait(lambda: not model.solenoid_open(), rig.solenoid.watchdog_timeout_s + 1.0)
        assert time.monotonic() - killed <= rig.solenoid.watchdog_timeout_s + 0.1
        assert model.relay.dropouts == 1
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(5.0)
