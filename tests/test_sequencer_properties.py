"""Property-based: an exception or a Ctrl-C at any step of a view leaves every earlier run intact and
complete, the current one partial or aborted (or not yet begun), and the simulated rig with the fuel at
zero and the air flowing. A second Ctrl-C stops at once."""

from __future__ import annotations

import os
import signal

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sequencer_support import fast_rig, sim_bench, wait_until, write_plan

from acquisition.interrupts import OperatorStop
from acquisition.plan import load_plan
from foundation.layout import CampaignLayout
from foundation.runfile import open_run

KINDS = ("calibration", "unforced", "forced")
REQUESTED = {"calibration": 3, "unforced": 10, "forced": 100}
PROPERTY = settings(
    max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="module")
def bench():
    with sim_bench(fast_rig()) as b:
        yield b


@pytest.fixture(scope="module")
def steps(bench, tmp_path_factory):
    """The steps of a clean view, in order."""
    folder = tmp_path_factory.mktemp("clean")
    seen: list[str] = []
    result = run(bench, folder, seen.append)
    assert CampaignLayout(folder).run_state(-30.0, "forced") == "complete", (
        result.invalid,
        f"relay dropouts: {bench.model.relay.dropouts}",
    )
    return seen


def run(bench, folder, hook):
    plan = load_plan(write_plan(folder, [-30.0]))
    acq = bench.acquisition(plan, folder, on_step=hook)
    return acq.run_view(plan.views[0])


def at_index(index, action):
    count = [0]

    def hook(name):
        if count[0] == index:
            action()
        count[0] += 1

    return hook


def check_runs(folder) -> dict[str, str]:
    """Earlier runs complete and readable, the current one partial/aborted/missing, later ones missing."""
    layout = CampaignLayout(folder)
    states = {k: layout.run_state(-30.0, k) for k in KINDS}
    current = next((i for i, k in enumerate(KINDS) if states[k] != "complete"), len(KINDS))
    for kind in KINDS[:current]:
        with open_run(layout.run_path(-30.0, kind)) as f:
            assert f["camera/frames"].shape[0] == REQUESTED[kind]
    if current < len(KINDS):
        assert states[KINDS[current]] in ("partial", "aborted", "missing"), states
        assert all(states[k] == "missing" for k in KINDS[current + 1 :]), states
    return states


def check_rig_safe(bench):
    model = bench.model
    # the relay drops out a watchdog time after the last heartbeat edge
    wait_until(bench, lambda: not model.solenoid_open() and model.fuel_slpm() < 0.25,
               bench.watchdog_s + 1.0)  # fmt: skip
    assert model.flows["fuel"].setpoint_slpm == 0.0
    wait_until(bench, lambda: model.air_slpm() > 50.0, 3.0)  # air left flowing to purge and cool


@PROPERTY
@given(data=st.data())
def test_exception_at_any_step(bench, steps, tmp_path_factory, data):
    index = data.draw(st.integers(0, len(steps) - 1), label=f"step of {len(steps)}")
    folder = tmp_path_factory.mktemp("exception")

    def fail():
        raise RuntimeError(f"injected at {steps[index]!r}")

    with pytest.raises(RuntimeError, match="injected"):
        run(bench, folder, at_index(index, fail))
    check_runs(folder)
    check_rig_safe(bench)


@PROPERTY
@given(data=st.data())
def test_ctrl_c_at_any_step_finishes_the_safe_shutdown(bench, steps, tmp_path_factory, data):
    index = data.draw(st.integers(0, len(steps) - 1), label=f"step of {len(steps)}")
    folder = tmp_path_factory.mktemp("ctrl_c")
    with pytest.raises(OperatorStop):
        run(bench, folder, at_index(index, lambda: os.kill(os.getpid(), signal.SIGINT)))
    states = check_runs(folder)
    if all(state == "complete" for state in states.values()):
        # Ctrl-C during the final shutdown: the view is complete and the rig shut down normally
        wait_until(bench, lambda: not bench.model.solenoid_open() and bench.model.fuel_slpm() < 0.25,
                   bench.watchdog_s + 1.0)  # fmt: skip
    else:
        check_rig_safe(bench)


def test_second_ctrl_c_is_an_immediate_emergency_stop(bench, tmp_path):
    def twice():
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)

    plan = load_plan(write_plan(tmp_path, [-30.0]))
    acq = bench.acquisition(
        plan, tmp_path, on_step=lambda name: twice() if name == "unforced: record" else None
    )
    with pytest.raises(KeyboardInterrupt, match="second Ctrl-C"):
        acq.run_view(plan.views[0])
    assert acq.session.estop.report.reason == "second Ctrl-C (operator)"
    assert CampaignLayout(tmp_path).run_state(-30.0, "unforced") == "aborted"
    check_rig_safe(bench)
