"""SIGKILL at any step (a subprocess running ``ctc acquire`` against the simulated rig served here):
earlier runs stay complete, the current one partial, and the simulated relay closes the fuel by its
watchdog. A simulated 15-view campaign killed in the middle of a view resumes with nothing lost."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sequencer_support import (
    fast_rig,
    relay_watchdog_s,
    rig_toml,
    sim_bench,
    wait_until,
    write_plan,
    write_small_plan,
)

import ctc.rig_session  # noqa: F401  (registers the simulated camera, DAQ and generator)
from acquisition.plan import load_plan
from ctc.cli.main import main
from foundation.clock import ScaledClock
from foundation.layout import CampaignLayout
from foundation.runfile import open_run
from sim.serve import serving

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("calibration", "unforced", "forced")


def ctc(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen(
        [sys.executable, "-m", "ctc.cli.main", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


def kill_at(process: subprocess.Popen, log: Path, ready, timeout_s: float = 60.0) -> list[str]:
    """SIGKILL ``process`` once ``ready(step_lines)`` holds for the campaign log's step lines."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        lines = log.read_text().splitlines() if log.exists() else []
        steps = [line.split("step: ", 1)[1] for line in lines if "acquisition.session: step: " in line]
        if ready(steps):
            process.send_signal(signal.SIGKILL)
            process.wait(10)
            return steps
        if process.poll() is not None:
            raise AssertionError(
                f"ctc ended early ({process.returncode}): {process.stderr.read().decode()[-2000:]}"
            )
        time.sleep(0.002)
    process.kill()
    raise AssertionError("the step never came")


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass
class Served:
    """The simulated rig served in this process; only the ``ctc`` subprocess opens its devices."""

    services: object
    rig_file: Path
    clock: ScaledClock

    @property
    def model(self):
        return self.services.model

    @property
    def rig(self):
        return self.services.rig

    @property
    def watchdog_s(self) -> float:
        return relay_watchdog_s(self)


@pytest.fixture(scope="module")
def steps(tmp_path_factory):
    """The steps of a clean view (recorded in-process on a simulated rig of its own)."""
    folder = tmp_path_factory.mktemp("clean")
    plan = load_plan(write_plan(folder, [-30.0]))
    seen: list[str] = []
    with sim_bench(fast_rig()) as bench:
        bench.acquisition(plan, folder, on_step=seen.append).run_view(plan.views[0])
    return seen


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    rig = fast_rig()
    clock = ScaledClock(rig.sim.clock_speed)
    with serving(rig, clock) as services:
        path = tmp_path_factory.mktemp("rig") / "live.toml"
        path.write_text(rig_toml(services.rig), encoding="utf-8")
        yield Served(services, path, clock)


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_sigkill_at_any_step(live, steps, tmp_path_factory, data):
    bench, rig = live, live.rig_file
    index = data.draw(st.integers(0, len(steps) - 1), label="step")
    folder = tmp_path_factory.mktemp("sigkill")
    plan = write_plan(folder, [-30.0])
    layout = CampaignLayout(folder)
    process = ctc(
        "acquire",
        "--config",
        str(plan),
        "--rig",
        str(rig),
        "--yes",
        "--no-progress",
        "--view-angle-deg",
        "-30",
    )
    kill_at(process, layout.log_path, lambda seen: len(seen) > index)
    killed_s = bench.clock.now()
    model = bench.model
    was_open = model.solenoid_open()
    wait_until(bench, lambda: not model.solenoid_open(), bench.watchdog_s + 1.0)
    if was_open:  # the heartbeat died with the process: the relay drops out by its watchdog
        dropout_s = model.relay.last_rising_s + model.relay.timeout_s
        assert dropout_s - killed_s <= bench.watchdog_s
    wait_until(bench, lambda: model.fuel_slpm() < 0.25, 3.0)
    states = {k: layout.run_state(-30.0, k) for k in KINDS}
    current = next((i for i, k in enumerate(KINDS) if states[k] != "complete"), len(KINDS))
    for kind in KINDS[:current]:
        with open_run(layout.run_path(-30.0, kind)) as f:
            assert f["camera/frames"].shape[0] > 0
    assert all(states[k] in ("partial", "missing") for k in KINDS[current:]), states


def test_fifteen_view_campaign_killed_mid_view_resumes_with_nothing_lost(tmp_path, capsys):
    angles = [float(a) for a in range(-70, 71, 10)]
    plan = tmp_path / "campaign.toml"
    write_small_plan(tmp_path, ", ".join(f"{{angle_deg = {a}}}" for a in angles))
    rig = tmp_path / "rig.toml"  # sim:// endpoints: the campaign process serves the simulated rig itself
    rig.write_text(rig_toml(fast_rig()), encoding="utf-8")
    layout = CampaignLayout(tmp_path)
    args = ["campaign", "run", "--config", str(plan), "--rig", str(rig), "--yes", "--no-progress"]
    process = ctc(*args)

    def middle_of_view_plus_0(seen: list[str]) -> bool:
        return "view +0.0: start" in seen and "unforced: record" in seen[seen.index("view +0.0: start") :]

    kill_at(process, layout.log_path, middle_of_view_plus_0, timeout_s=120.0)
    before = {p.relative_to(tmp_path): digest(p) for p in tmp_path.glob("view_*/*.h5")}
    assert len(before) >= 7 * 3 + 1  # views -70..-10 complete, and the calibration of view 0
    assert layout.run_state(0.0, "unforced") == "partial"
    assert main(["campaign", "status", "--config", str(plan), "--json"]) == 0
    pending = json.loads(capsys.readouterr().out)["pending"]
    assert pending[0] == {"angle_deg": 0.0, "kind": "unforced"} and len(pending) == 2 + 7 * 3
    assert main(args) == 0  # resume
    capsys.readouterr()
    for relative, value in before.items():
        assert digest(tmp_path / relative) == value, f"{relative} changed on resume"
    assert not list(tmp_path.glob("view_*/*.partial"))
    for angle in angles:
        for kind in KINDS:
            with open_run(layout.run_path(angle, kind)) as f:
                assert f.attrs["view_angle_deg"] == angle and f["camera/frames"].shape[0] > 0
    assert main(["campaign", "status", "--config", str(plan), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["pending"] == []
