"""The hot-time ledger: what it says after a clean cool-down, after a process died with the flame lit, and
with a torn last line; another process's lines are mapped onto this clock by the wall time elapsed."""

from __future__ import annotations

import json
import time

from acquisition.hot_ledger import LEDGER_NAME, TICK_S, HotTimeLedger
from foundation.clock import ManualClock


def test_flame_time_adds_up_until_a_cool_down_resets_it(tmp_path):
    clock = ManualClock(100.0)
    ledger = HotTimeLedger(tmp_path, clock)
    ledger.flame(True)
    clock.advance(30.0)
    ledger.flame(False)
    clock.advance(10.0)
    ledger.flame(True)
    clock.advance(20.0)
    ledger.flame(False)
    state = ledger.state(cool_down_s=600.0)
    assert state.hot_s == 50.0 and state.cool_down_remaining_s == 600.0 and not state.flame_was_lit
    clock.advance(100.0)
    assert ledger.state(600.0).cool_down_remaining_s == 500.0
    ledger.cooled()
    assert ledger.state(600.0).hot_s == 0.0 and ledger.state(600.0).cool_down_remaining_s == 0.0


def test_a_process_that_died_with_the_flame_lit_owes_the_cool_down_from_its_last_tick(tmp_path):
    # what a process killed with the flame lit left: flame_on 100 s ago, a tick every 5 s until 80 s ago
    wall = time.time()
    lines = [("flame_on", 100.0)] + [("burning", ago) for ago in (95.0, 90.0, 85.0, 80.0)]
    (tmp_path / LEDGER_NAME).write_text(
        "".join(
            json.dumps({"event": e, "wall_s": wall - ago, "clock_s": 1e6 - ago, "process": "dead"}) + "\n"
            for e, ago in lines
        ),
        encoding="ascii",
    )
    clock = ManualClock(5000.0)  # the new process's clock: the dead one's times map by the wall time
    state = HotTimeLedger(tmp_path, clock).state(cool_down_s=600.0)
    assert state.flame_was_lit
    assert abs(state.hot_s - (20.0 + TICK_S)) < 0.5  # it may have burnt until one tick after the last one
    assert abs(state.cool_down_remaining_s - (600.0 - (80.0 - TICK_S))) < 0.5


def test_a_torn_last_line_is_skipped(tmp_path):
    clock = ManualClock(0.0)
    ledger = HotTimeLedger(tmp_path, clock)
    ledger.flame(True)
    clock.advance(10.0)
    ledger.flame(False)
    with open(tmp_path / LEDGER_NAME, "a", encoding="ascii") as f:
        f.write(json.dumps({"event": "cooled", "wall_s": 1.0})[:20])  # killed mid-write
    assert [e for e, _ in ledger.events()] == ["flame_on", "flame_off"]
    assert ledger.state(600.0).hot_s == 10.0
