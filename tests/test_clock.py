"""Clocks: simulated time runs faster than real time; the manual clock only moves when told."""

from __future__ import annotations

import time

import pytest

from foundation.clock import Clock, ManualClock, ScaledClock, SystemClock


@pytest.mark.parametrize("clock", [SystemClock(), ScaledClock(5.0), ManualClock()])
def test_every_clock_fits_the_protocol(clock):
    assert isinstance(clock, Clock)
    t0 = clock.now()
    clock.sleep(0.01)
    assert clock.now() >= t0 + 0.01 * 0.99


def test_scaled_clock_runs_faster_than_real_time():
    clock = ScaledClock(50.0)
    real0, sim0 = time.monotonic(), clock.now()
    clock.sleep(5.0)  # 0.1 s real
    real, sim = time.monotonic() - real0, clock.now() - sim0
    assert 0.09 <= real < 0.5
    assert sim == pytest.approx(50.0 * real, rel=0.01)


def test_manual_clock_advances_only_when_told():
    clock = ManualClock(start_s=10.0)
    assert clock.now() == 10.0
    real0 = time.monotonic()
    clock.sleep(3600.0)
    assert time.monotonic() - real0 < 0.1
    assert clock.now() == 3610.0
    clock.advance(0.5)
    assert clock.now() == 3610.5
    with pytest.raises(ValueError):
        clock.advance(-1.0)


def test_scaled_clock_refuses_a_bad_speed():
    with pytest.raises(ValueError, match="speed must be > 0"):
        ScaledClock(0.0)


def test_a_real_time_margin_grows_with_the_clock_speed():
    from foundation.clock import ManualClock, ScaledClock, SystemClock, real_margin_s

    assert real_margin_s(ScaledClock(10.0), 2.0) == 20.0
    assert real_margin_s(ScaledClock(0.5), 2.0) == 1.0
    assert real_margin_s(SystemClock(), 2.0) == 2.0
    assert real_margin_s(ManualClock(), 2.0) == 2.0
