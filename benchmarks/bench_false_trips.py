"""Rehearsal sittings with both cores kept busy: count the interlock trips and the worst heartbeat gap.

Drives the simulated rig as the README's rehearsal does: ``ctc sim serve`` in one process, one
``ctc acquire --yes`` per sitting in another (a different view each time; calibration, unforced run,
hot tuning, forced run, shutdown). The bench rig is the embedded simulated rig (clock x10; heartbeat
0.1 s and watchdog 1.5 s, both real time) with a 30 s cool-down so that a sitting takes seconds, not minutes, and the
camera read out in chunks of 32 frames with a 60 s reply timeout (the simulated camera renders on the
same busy cores; its timeouts are not what is measured). First one
sitting on the machine as it is (the baseline), then ``--sittings`` sittings with one busy-loop process
per core besides. Prints, per phase, the trips (a sitting whose emergency stop fired), the worst real
time between two heartbeat edges the acquiring process wrote (``FuelSolenoid`` logs it at each close in
``campaign.log``), the false fuel-offs (relay dropouts beyond one per heartbeat train: the fuel cut
while the heartbeat still ran), the real-time margin the rig leaves (watchdog - period) and the ratio of
that margin to the worst gap beyond the period. Exits 1 unless the loaded sittings had neither. Not run
by the tests.

    python benchmarks/bench_false_trips.py [--sittings 10] [--out /tmp/ctc-bench-trips]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.cpu_load import busy_cores
from foundation.config import default_sim_rig, load_rig
from foundation.config.writer import dump_toml
from foundation.simlink import SimLinkClient

ROOT = Path(__file__).resolve().parents[1]

PLAN = """name = "false-trip bench"
views = [{views}]

[calibration]
images = 10

[unforced]
frames = 200
frame_rate_hz = 100

[forced]
frames = 1000
frame_rate_hz = 10000
"""

VIEWS_DEG = [-60.0, -50.0, -40.0, -30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]


def _ctc(*argv: str, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "ctc", *argv], cwd=ROOT, env=env, text=True, **kwargs)


GAP_LINE = re.compile(r"fuel solenoid: closed \(worst heartbeat gap (\d+) ms of real time\)")
OPEN_LINE = "fuel solenoid: heartbeat started"


def _log_since(log: Path, start: int) -> tuple[float, int, int]:
    """From byte ``start`` of the campaign log: the worst heartbeat gap logged (real s), the heartbeat
    trains started, and the end offset."""
    text = log.read_bytes()[start:].decode("utf-8", "replace") if log.exists() else ""
    gaps = [int(m.group(1)) / 1000.0 for m in GAP_LINE.finditer(text)]
    return max(gaps, default=0.0), text.count(OPEN_LINE), start + len(text.encode("utf-8"))


def _relay_dropouts(link: str) -> int:
    host, _, port = link.rpartition(":")
    client = SimLinkClient(host, int(port))
    try:
        return int(client.call("solenoid.state", {})[0]["dropouts"])
    finally:
        client.close()


def _sittings(count: int, views: list[float], plan: Path, live: Path) -> tuple[int, list[str]]:
    trips, notes = 0, []
    for angle in views[:count]:
        started = time.monotonic()
        sitting = _ctc(
            "acquire", "--config", str(plan), "--rig", str(live), "--view-angle-deg", str(angle),
            "--yes", "--no-progress", stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        )  # fmt: skip
        out, err = sitting.communicate(timeout=900)
        tripped = sitting.returncode != 0 or "EMERGENCY STOP" in err
        trips += tripped
        notes.append(
            f"  view {angle:+6.1f} deg: {'TRIP' if tripped else 'ok  '} exit {sitting.returncode} "
            f"{time.monotonic() - started:5.1f} s"
            + (
                f"  {next((ln for ln in err.splitlines() if 'EMERGENCY' in ln or 'error' in ln), '')}"
                if tripped
                else ""
            )
        )
        print(notes[-1], flush=True)
    return trips, notes


def _phase(
    name: str, views: list[float], plan: Path, live: Path, link: str, log_at: int, watchdog_s: float
) -> tuple:
    """One sitting per view: (name, sittings, trips, false fuel-offs, worst heartbeat gap s, load, log end).

    Each heartbeat train ends in at most one relay dropout, a watchdog time after its close (none when the
    next train starts sooner); a dropout more is the relay cutting the fuel while the heartbeat still ran
    (a gap longer than the watchdog). A lit flame put out so also trips the flame interlock."""
    print(f"{name}: {len(views)} sitting(s), load average {os.getloadavg()[0]:.1f}", flush=True)
    dropouts = _relay_dropouts(link)
    trips, _ = _sittings(len(views), views, plan, live)
    time.sleep(watchdog_s + 0.5)  # the last train's dropout, a watchdog time (real) after its close
    gap_s, trains, log_at = _log_since(plan.parent / "campaign.log", log_at)
    false_offs = max(0, _relay_dropouts(link) - dropouts - trains)
    return name, len(views), trips, false_offs, gap_s, os.getloadavg()[0], log_at


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sittings", type=int, default=10, help="loaded sittings in a row (10)")
    parser.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "ctc-bench-trips")
    args = parser.parse_args(argv)
    if not 1 <= args.sittings <= len(VIEWS_DEG) - 1:
        parser.error(f"--sittings {args.sittings}: allowed 1..{len(VIEWS_DEG) - 1}")
    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    data = default_sim_rig().model_dump(mode="json", exclude_none=True)
    data["safety"]["cool_down_s"] = 30.0
    # the simulated camera renders its frames on the same busy cores: smaller read-out chunks and a longer
    # reply timeout keep a slow render from counting as a lost camera (that is not what is measured here)
    data["camera"].update({"readout_chunk_frames": 32, "connect_timeout_s": 60.0})
    rig_path = args.out / "bench-rig.toml"
    rig_path.write_text(dump_toml(data), encoding="utf-8")
    rig = load_rig(rig_path)
    live = args.out / "live.toml"
    plan = args.out / "campaign.toml"
    plan.write_text(PLAN.format(views=", ".join(f"{{angle_deg = {a}}}" for a in VIEWS_DEG)), encoding="utf-8")
    speed, solenoid = rig.sim.clock_speed, rig.solenoid
    margin_real_s = solenoid.watchdog_timeout_s - solenoid.heartbeat_period_s  # real seconds at any speed
    server = _ctc("sim", "serve", "--rig", str(rig_path), "--write-rig", str(live), stdout=subprocess.PIPE,
                  stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        link = json.loads(server.stdout.readline())["simlink"]
        print(f"bench rig: clock x{speed:g}, heartbeat {solenoid.heartbeat_period_s:g} s, watchdog "
              f"{solenoid.watchdog_timeout_s:g} s: real-time margin {margin_real_s * 1000:.0f} ms")  # fmt: skip
        baseline = _phase(
            "baseline (no extra load)", [VIEWS_DEG[-1]], plan, live, link, 0, solenoid.watchdog_timeout_s
        )
        with busy_cores() as busy:
            loaded = _phase(f"loaded ({busy} busy processes)", VIEWS_DEG[: args.sittings], plan, live, link,
                            baseline[-1], solenoid.watchdog_timeout_s)  # fmt: skip
        results = [baseline[:-1], loaded[:-1]]
        print()
        print(f"{'phase':<32} {'sittings':>8} {'trips':>6} {'false fuel-offs':>15} {'worst gap ms':>13} "
              f"{'margin/excess':>14} {'load':>5}")  # fmt: skip
        period_real_s = solenoid.heartbeat_period_s
        for phase, count, trips, false_offs, gap_s, load in results:
            excess_s = max(gap_s - period_real_s, 1e-6)
            print(f"{phase:<32} {count:>8} {trips:>6} {false_offs:>15} {gap_s * 1000:>13.0f} "
                  f"{margin_real_s / excess_s:>14.2f} {load:>5.1f}")  # fmt: skip
        loaded_trips = results[-1][2] + results[-1][3]
        print(f"\nloaded: {results[-1][2]} trips and {results[-1][3]} false fuel-offs in {args.sittings} sittings; "
              f"worst heartbeat gap {results[-1][4] * 1000:.0f} ms real against the {margin_real_s * 1000:.0f} ms "
              "margin")  # fmt: skip
        return 0 if loaded_trips == 0 else 1
    finally:
        server.terminate()
        server.wait(timeout=20)


if __name__ == "__main__":
    sys.exit(main())
