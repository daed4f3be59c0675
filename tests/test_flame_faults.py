"""The fault matrix of the flame safety: every injection point at every phase of a sitting, on the
wire-level simulated rig with its flame monitor (the simulated rig's flame state). Flame-outs are injected
over the simulator link (``rig.flameout``, as against ``ctc sim serve``), a silent fuel MFC on its bus.

Each case asserts: no fuel flows unburnt for more than 0.5 s (simulated) after a flame-out, nor longer
than the ignition timeout (plus the monitor's reaction) at ignition; every stop cuts the fuel first; every
run before the faulty one is complete and intact; the rig ends safe (solenoid closed, air on)."""

from __future__ import annotations

import threading

import pytest
from flame_support import unburnt_intervals
from sequencer_support import SAVED_FORCING, fast_rig, sim_bench, wait_until, write_small_plan
from test_acquisition_faults import saved_setting

from acquisition.forcing_setting import save_setting
from acquisition.plan import load_plan
from foundation.errors import CtcError
from foundation.layout import CampaignLayout
from foundation.runfile import open_run
from foundation.simlink import SimLinkClient

BUS = "alicat:sim://alicat"
KINDS = ("calibration", "unforced", "forced")
UNBURNT_MAX_S = 0.5
PHASES = {
    "cold_runs": ("calibration: record", "calibration"),
    "ignition": ("ignite", "unforced"),
    "unforced": ("unforced: record", "unforced"),
    "hot_tuning": ("forced: tune the forcing hot", "forced"),
    "forced_recording": ("forced: record", "forced"),
    "forced_download": ("forced: download frames", "forced"),
    "cool_down": ("cool down", None),
}
"""Phase -> (the step that starts it, the run being recorded then)."""
INJECTIONS = ("fuel_interruption", "lean_blowout", "spontaneous", "fuel_mfc_silent")
FLAME_PHASES = ("ignition", "unforced", "hot_tuning", "forced_recording", "forced_download")


@pytest.fixture(scope="module")
def bench():
    # simulated time at x4: the 0.5 s limit is 125 ms of real time for the flame thread and the stop on
    # a loaded two-core machine (the heartbeat and the relay's watchdog are real time at any speed)
    with sim_bench(fast_rig(clock_speed=4.0)) as b:
        yield b


@pytest.fixture(scope="module")
def link(bench):
    host, port = bench.services.link.address
    client = SimLinkClient(host, port)
    yield client
    client.close()


@pytest.fixture(autouse=True)
def clean(bench, link):
    yield
    bench.device(BUS).clear_faults()
    link.call("rig.clear_flameout")


def inject(bench, link, what: str) -> None:
    if what == "fuel_mfc_silent":
        bench.device(BUS).inject("C", "silence", count=None)
    else:
        link.call("rig.flameout", {"kind": what})


def injector(bench, link, phase: str, what: str, acq: list):
    """The step hook that injects ``what`` when ``phase`` begins (at ignition: once the flame is confirmed).

    The hook then holds the sequence until the interlocks trip (a silent MFC is noticed after a few wire
    timeouts, real seconds), so the trip lands in the phase under test whatever the machine's load; the
    0.5 s limit is checked on the simulator's own records, not on this wait."""
    step = PHASES[phase][0]
    silent = what == "fuel_mfc_silent"

    def when_lit():  # once the ignition is confirmed (a flame-out before that is simply lit again)
        wait_until(bench, lambda: acq[0].session.monitor.flame_lit, 10.0)
        inject(bench, link, what)

    def hook(name):
        if name != step:
            return
        if phase == "ignition" and not silent:
            threading.Thread(target=when_lit, daemon=True).start()
            return
        inject(bench, link, what)
        if phase in FLAME_PHASES:  # the trip lands in this phase's run, however short the run is
            wait_until(bench, lambda: acq[0].session.estop.tripped, 60.0 if silent else 5.0)

    return hook


def expected_trip(phase: str, what: str) -> bool:
    if phase == "cool_down":
        return False  # the flame is out and the fuel verified off: nothing to trip on
    if phase == "cold_runs":
        return what == "fuel_mfc_silent"  # found by the fuel setpoint zero, before the solenoid opens
    return True


def cases():
    """Every phase x injection; the heavy ones (a silent MFC costs real wire timeouts; a flame-out where no
    flame burns is a whole clean view) are marked slow, but for one flame-out kind per flameless phase."""
    for phase in PHASES:
        for what in INJECTIONS:
            heavy = what == "fuel_mfc_silent" or (phase not in FLAME_PHASES and what != "spontaneous")
            yield pytest.param(phase, what, id=f"{phase}-{what}", marks=[pytest.mark.slow] if heavy else [])


@pytest.mark.parametrize(("phase", "what"), list(cases()))
def test_fault_matrix(bench, link, tmp_path, phase, what):
    model = bench.model
    start_s = bench.clock.now()
    opened_before = len(model.relay.switches)
    extra = ""
    if phase != "hot_tuning":
        save_setting(tmp_path / "saved.toml", saved_setting(0.6))
        extra = SAVED_FORCING
    plan = load_plan(write_small_plan(tmp_path, extra=extra))
    acq: list = []
    acquisition = bench.acquisition(plan, tmp_path, on_step=injector(bench, link, phase, what, acq))
    acq.append(acquisition)
    tripped = expected_trip(phase, what)
    if tripped:
        with pytest.raises(CtcError):
            acquisition.run_view(plan.views[0])
    else:
        result = acquisition.run_view(plan.views[0])
        assert set(result.runs.values()) == {"complete"}, model.relay.switches
    s = acquisition.session
    bench.device(BUS).clear_faults()
    wait_until(bench, lambda: not model.solenoid_open() and model.fuel_slpm() < 0.25, bench.watchdog_s + 5.0)

    # no fuel unburnt beyond the limits
    for interval in unburnt_intervals(model, since_s=start_s):
        limit = (
            UNBURNT_MAX_S
            if interval.cause == "flameout"
            else bench.rig.safety.ignition_timeout_s + UNBURNT_MAX_S
        )
        assert interval.duration_s <= limit, (interval, s.estop.report)
    if phase in FLAME_PHASES and what != "fuel_mfc_silent":
        assert s.monitor.tripped is not None and s.monitor.tripped.kind == "flame", s.estop.report
    if phase == "cold_runs" and what == "fuel_mfc_silent":
        assert len(model.relay.switches) == opened_before  # found before the solenoid could open
    # every stop cuts the fuel first
    report = s.estop.report
    assert (report is not None) == tripped
    if report is not None:
        assert [step.name for step in report.steps[:2]] == ["fuel solenoid closed", "fuel fuel setpoint zero"]
    # every earlier run intact; the current one not complete
    layout = CampaignLayout(tmp_path)
    current = PHASES[phase][1] if tripped else None
    if phase == "cold_runs" and tripped:
        current = "unforced"  # the silent fuel MFC is found at "fuel on", after the cold runs
    if phase == "ignition" and what != "fuel_mfc_silent":
        # injected from a thread once the flame is confirmed, the flame-out may land after the short unforced
        # run on a loaded machine: the trip's run is the first that is not complete
        current = next(k for k in KINDS if layout.run_state(-30.0, k) != "complete")
    before = KINDS if current is None else KINDS[: KINDS.index(current)]
    for kind in before:
        assert layout.run_state(-30.0, kind) == "complete"
        with open_run(layout.run_path(-30.0, kind)) as f:
            assert f["camera/frames"].shape[0] > 0
    if current is not None:
        assert layout.run_state(-30.0, current) in ("aborted", "missing", "partial")
    wait_until(bench, lambda: model.air_slpm() > 50.0 or not tripped, 3.0)


def view_with(bench, tmp_path, hook):
    wait_until(
        bench, lambda: not bench.model.solenoid_open(), bench.watchdog_s + 5.0
    )  # the last case's relay
    save_setting(tmp_path / "saved.toml", saved_setting(0.6))
    plan = load_plan(write_small_plan(tmp_path, extra=SAVED_FORCING))
    acquisition = bench.acquisition(plan, tmp_path, on_step=hook)
    with pytest.raises(CtcError):
        acquisition.run_view(plan.views[0])
    return acquisition.session


def at(step, action):
    return lambda name: action() if name == step else None


def test_a_flame_out_in_the_unforced_download_trips_at_once_and_nothing_more_is_recorded(
    bench, link, tmp_path
):
    s = view_with(
        bench, tmp_path, at("unforced: download frames", lambda: inject(bench, link, "spontaneous"))
    )
    flameout_s = bench.model.flameouts[-1][0]
    assert s.monitor.tripped.kind == "flame" and s.monitor.tripped.time_s - flameout_s <= UNBURNT_MAX_S
    layout = CampaignLayout(tmp_path)
    assert layout.run_state(-30.0, "calibration") == "complete"
    assert layout.run_state(-30.0, "unforced") == "aborted"  # its frames came after the flame went out
    assert layout.run_state(-30.0, "forced") == "missing"
    samples = s.monitor.flame_log(flameout_s - 5.0, s.monitor.tripped.time_s)
    # while it burnt, the monitor saw it burn: every sample from the flame's lighting to a period before
    # the flame-out (a read under way at the flame-out may return either state). On a loaded machine
    # the short unforced run may end within one monitor period of the ignition, whose own read of the
    # same sensor confirmed the flame: then no sample falls in between.
    lit_s = max(t for t, on in bench.model.flame_events if on and t < flameout_s)
    assert all(lit for t, lit in samples if lit_s < t < flameout_s - s.monitor.period_s)
    # then saw it out, and that tripped: the sample is stamped before its read, so a read under way at
    # the flame-out can be stamped just before it
    assert samples[-1][0] > flameout_s - s.monitor.period_s and not samples[-1][1]


def test_a_lean_blow_out_trips_on_the_flame_not_after_the_mixture_delay(bench, link, tmp_path):
    phi = {}

    def blow_out():
        inject(bench, link, "lean_blowout")
        phi["injected_s"] = bench.clock.now()

    s = view_with(bench, tmp_path, at("unforced: record", blow_out))
    wait_until(bench, lambda: bench.model.phi() < 0.39, 1.0)  # the mixture did run down to phi 0.381
    trip = s.monitor.tripped
    assert trip.kind == "flame"
    assert trip.time_s - phi["injected_s"] <= UNBURNT_MAX_S < bench.rig.safety.flow_deviation_delay_s


def test_a_fuel_mfc_silent_at_fuel_on_and_no_flame_trips_within_the_ignition_timeout(bench, link, tmp_path):
    def dead_start():  # the unit took its setpoint, then stops answering; the igniter sparks in vain
        link.call("rig.igniter", {"works": False})
        bench.device(BUS).inject("C", "silence", count=None)

    wait_until(bench, lambda: not bench.model.solenoid_open(), bench.watchdog_s + 5.0)
    start_s = bench.clock.now()
    try:
        s = view_with(bench, tmp_path, at("ignite", dead_start))
    finally:
        link.call("rig.igniter", {"works": True})
    bench.device(BUS).clear_faults()
    wait_until(bench, lambda: not bench.model.solenoid_open(), bench.watchdog_s + 5.0)
    timeout = bench.rig.safety.ignition_timeout_s
    report = s.estop.report
    assert report is not None and report.steps[0].name == "fuel solenoid closed"
    opened = first_energised(bench.model, start_s)
    assert report.steps[0].time_s - opened <= timeout + UNBURNT_MAX_S
    # the silent unit cannot be told zero: the solenoid's relay cuts the fuel, its watchdog time later
    (unlit,) = unburnt_intervals(bench.model, since_s=start_s)
    assert not report.step("fuel fuel setpoint zero").ok
    watchdog = bench.watchdog_s
    assert unlit.cause == "ignition" and unlit.duration_s <= timeout + UNBURNT_MAX_S + watchdog


def first_energised(model, since_s):
    return next(t for t, on in model.relay.switches if on and t > since_s)
