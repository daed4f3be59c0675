"""The operator's live view in a real browser (headless Chromium) on the wire-level simulated rig.

One simulated rig, one live server and one browser for the module: the page shows a flow change after
a setpoint is set, the spin ratio after a tuning record, the trip reason after an injected fault, and
the interlock period stays bounded with ten pages open (the pages never delay the control loop).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from browser_support import chromium, text_of, wait_for
from sequencer_support import fast_rig, rig_toml, sim_bench, write_plan

from acquisition.live import ForcingTap, SittingSampler
from acquisition.plan import load_plan
from acquisition.pressure_recorder import DaqPressureRecorder
from acquisition.procedures import air_on
from acquisition.session import EmergencyStopped
from acquisition.tuning import TuningOptions, TuningTarget, drive_groups, tune_forcing
from ctc.live.server import LiveServer
from foundation.live_feed import LiveFeed
from instruments.kulite import KuliteChain

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bench():
    with sim_bench(fast_rig(clock_speed=4.0, watchdog_timeout_s=1.75)) as b:
        yield b


@pytest.fixture(scope="module")
def browser():
    with chromium() as driver:
        yield driver


@pytest.fixture
def live():
    feed = LiveFeed()
    server = LiveServer(feed, title="test rig").start()
    try:
        yield feed, server
    finally:
        server.close()


@pytest.fixture
def sitting(bench, live, tmp_path):
    """A sitting with the air on and the interlocks armed (no fuel), publishing on the live feed."""
    feed, _ = live
    s = bench.acquisition(load_plan(write_plan(tmp_path, [0.0])), tmp_path, feed=feed).new_session()
    sampler = SittingSampler(feed, lambda: s).start()
    try:
        air_on(s)
        s.monitor.arm()
        yield s
    finally:
        sampler.close()
        s.monitor.close()
        for flow in bench.model.flows.values():
            flow.max_flow_fraction = 1.25
        for name in bench.rig.mfc_units("air"):
            bench.devices.mfcs[name].set_flow_slpm(0.0)


def flow_shown(browser, name: str) -> float | None:
    text = text_of(browser, f"flow-{name}")
    return None if text in ("", "–") else float(text)


def test_the_page_shows_a_flow_change_after_a_set(bench, browser, live, sitting):
    _, server = live
    browser.get(server.url)
    start = sitting.setpoints.mfc_slpm["air1"]
    wait_for(
        lambda: (f := flow_shown(browser, "air1")) is not None and abs(f - start) < 0.05 * start,
        what="air1 at its setpoint",
    )
    new = round(start * 0.8, 1)
    sitting.monitor.expect({"air1": new})
    sitting.devices.mfcs["air1"].set_flow_slpm(new)
    wait_for(lambda: abs(flow_shown(browser, "air1") - new) < 0.05 * new, what=f"air1 near {new} SLPM")
    assert float(text_of(browser, "setpoint-air1")) == pytest.approx(new, abs=0.01)
    assert text_of(browser, "armed") == "armed"
    assert text_of(browser, "solenoid-state") == "closed"  # no fuel in this sitting


def test_the_page_shows_the_spin_ratio_after_a_tuning_record(bench, browser, live):
    feed, server = live
    rig = bench.rig
    browser.get(server.url)
    recorder = DaqPressureRecorder(bench.devices.daq, KuliteChain(rig.sensors), rig.daq.sample_rate_hz,
                                   range_v=rig.daq.range_v)  # fmt: skip
    target = TuningTarget(0.5, 400.0, 955.0)
    options = TuningOptions(record_s=0.3, settle_s=0.1, max_iterations=6, leave_on=False)
    result = tune_forcing(ForcingTap(bench.devices.forcing, feed), recorder, drive_groups(rig.speakers),
                          target, bench.clock, options, None, feed)  # fmt: skip
    last = result.steps[-1]
    wait_for(
        lambda: text_of(browser, "spin-ratio") == f"{last.spin_ratio:.3f}",
        what="the last record's spin ratio",
    )
    assert text_of(browser, "a-plus") == f"{last.a_plus_pa:.1f}"
    assert text_of(browser, "target-sr") == "0.500"
    assert text_of(browser, "tuning-record").startswith(f"{last.index} ")
    # the outputs were switched off at the end: a later message than the last record's
    wait_for(lambda: "ON" not in text_of(browser, "forcing"), what="the forcing outputs shown off")


def test_the_page_shows_the_trip_reason_after_an_injected_fault(bench, browser, live, sitting):
    _, server = live
    browser.get(server.url)
    wait_for(lambda: text_of(browser, "connection") == "live", what="the page connected")
    assert text_of(browser, "trip-reason") == "none"
    bench.model.flows["air2"].max_flow_fraction = 0.3  # air2 cannot reach its setpoint
    with pytest.raises(EmergencyStopped, match="mfc.air2 reads"):
        sitting.wait(30.0)
    reason = wait_for(lambda: (t := text_of(browser, "trip-reason")) != "none" and t, what="the trip reason")
    assert reason.startswith("deviation: mfc.air2 reads")
    wait_for(
        lambda: text_of(browser, "rule-deviation").startswith("TRIPPED: mfc.air2"), what="the rule tripped"
    )


def test_the_safe_stop_button_asks_first_and_then_takes_the_first_ctrl_c_path(bench, browser, live, sitting):
    feed, server = live
    feed.on_stop(sitting.interrupt.request)
    browser.get(server.url)
    wait_for(lambda: text_of(browser, "connection") == "live", what="the page connected")
    button = browser.find_element("id", "safe-stop")
    button.click()
    browser.switch_to.alert.dismiss()  # "no": nothing happens
    time.sleep(0.3)
    assert not sitting.interrupt.requested
    button.click()
    browser.switch_to.alert.accept()
    wait_for(lambda: sitting.interrupt.requested, what="the stop request")
    with pytest.raises(KeyboardInterrupt, match="operator stop"):
        sitting.checkpoint()  # the sequencer's next checkpoint runs the safe stop (OperatorStop)
    wait_for(
        lambda: text_of(browser, "stop-state").startswith("safe stop requested"), what="the page's stop state"
    )


def _interlock_periods(monitor, seconds: float) -> list[float]:
    """Real seconds between successive MFC rounds of the interlock thread over ``seconds``."""
    stamps: list[float] = []
    previous = monitor.on_readings

    def stamp(time_s, readings):
        stamps.append(time.monotonic())
        previous(time_s, readings)

    monitor.on_readings = stamp
    try:
        time.sleep(seconds)
    finally:
        monitor.on_readings = previous
    return [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


def test_ten_open_pages_do_not_delay_the_interlocks(bench, browser, live, sitting):
    feed, server = live
    browser.get("about:blank")
    alone = _interlock_periods(sitting.monitor, 2.0)
    tabs = []
    for _ in range(10):
        browser.switch_to.new_window("tab")
        browser.get(server.url)
        tabs.append(browser.current_window_handle)
    wait_for(lambda: len(server.pages) == 10, what="ten pages connected")
    feed_writes = threading.Event()

    def busy_feed():  # the pages get new data all the time, as during a hot run
        while not feed_writes.is_set():
            feed.set("wait", {"desc": "test", "remaining_s": time.monotonic() % 10, "total_s": 10.0})
            time.sleep(0.05)

    writer = threading.Thread(target=busy_feed, daemon=True)
    writer.start()
    try:
        watched = _interlock_periods(sitting.monitor, 3.0)
    finally:
        feed_writes.set()
        writer.join()
        for handle in tabs:
            browser.switch_to.window(handle)
            browser.close()
        browser.switch_to.window(browser.window_handles[0])
    assert len(alone) >= 10 and len(watched) >= 10
    median_alone, median_watched = statistics.median(alone), statistics.median(watched)
    print(
        f"interlock period: median {1000 * median_alone:.1f} ms alone, {1000 * median_watched:.1f} ms with ten pages"
    )
    # the pages may take CPU time from the interlock thread, never make it wait: a generous bound
    assert median_watched <= 2.0 * median_alone + 0.05


CAMPAIGN_TOML = """
name = "live"
views = [{angle_deg = -30.0}]
[camera]
resolution = [256, 256]
[calibration]
images = 2
[unforced]
frames = 20
frame_rate_hz = 100
[forced]
frames = 100
frame_rate_hz = 10000
"""

WATCHED = {
    "step": "step",
    "solenoid-state": "solenoid",
    "armed": "interlocks",
    "flow-air1": "flows",
    "spin-ratio": "tuning",
    "frame-info": "camera",
    "wait": "countdown",
    "hot-time": "hot time",
    "forcing": "generator",
}
"""The page's elements watched while the campaign runs (element id: what it shows)."""


def test_campaign_run_live_shows_every_panel_change_as_the_campaign_runs(browser, tmp_path):
    """``ctc campaign run --yes --live`` on the embedded simulated rig, in its own process: the printed URL, opened in the
    browser, shows every panel change; the campaign completes as it would without the view."""
    (tmp_path / "campaign.toml").write_text(CAMPAIGN_TOML, encoding="utf-8")
    (tmp_path / "rig.toml").write_text(
        rig_toml(fast_rig(cool_down_s=20.0)), encoding="utf-8"
    )  # 2 s of real time
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    argv = [
        "campaign",
        "run",
        "--config",
        "campaign.toml",
        "--rig",
        "rig.toml",
        "--yes",
        "--live",
        "--no-progress",
    ]
    process = subprocess.Popen([sys.executable, "-m", "ctc", *argv], cwd=tmp_path, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        url = None
        while url is None:
            line = process.stderr.readline()
            assert line, "the command ended before printing the live view's URL"
            if line.startswith("live view: "):
                url = line.split(": ", 1)[1].strip()
        assert url.startswith("http://127.0.0.1:") and "?token=" in url
        browser.get(url)
        seen: dict[str, set[str]] = {element: set() for element in WATCHED}
        while process.poll() is None:
            for element in WATCHED:
                try:
                    seen[element].add(text_of(browser, element))
                except Exception:  # the server has gone at the end of the campaign
                    break
            time.sleep(0.05)
        stderr = process.stderr.read()
        stdout = process.stdout.read()
    finally:
        if process.poll() is None:
            process.kill()
        process.wait()
    assert process.returncode == 0, stderr[-3000:]
    assert '"forced": "complete"' in stdout
    unchanged = [WATCHED[e] for e, texts in seen.items() if len(texts - {"", "–"}) < 2]
    assert unchanged == [], f"panels that never changed: {unchanged}; seen: {seen}"
    assert any(t.startswith("OPEN") for t in seen["solenoid-state"])
    assert any(t.startswith("last downloaded frame of the forced run") for t in seen["frame-info"])
