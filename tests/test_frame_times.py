"""Frame times from exposure pulses: sub-sample edges, filter delay, dropped/extra frames, clock drift."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.frame_times import (
    FLAG_AFTER_GAP,
    FLAG_EXTRA_PULSE,
    FLAG_FALLBACK,
    FLAG_NO_PULSE,
    frame_times,
    frame_timing,
    gate_centres,
    match_pulses,
    write_frame_timing,
)
from foundation.runfile import RunWriter, open_run
from sim.exposure_pulses import exposure_voltage

FS = 51200.0
SUB_SAMPLE = 0.05 / FS
"""Edge interpolation error bound: a twentieth of a sample (1 us at 51.2 kS/s)."""
DELAY = 38.4
RATE = 10000.0
GATE = 50e-6


def _exposures(n_slots, *, ppm=0.0, t0=1.234e-4, drop=()):
    """Exposure start times of a camera whose clock runs ``ppm`` fast, missing ``drop`` slots."""
    period = 1.0 / (RATE * (1 + ppm * 1e-6))
    slots = np.array([k for k in range(n_slots) if k not in set(drop)])
    return t0 + slots * period, slots, period


def _run(tmp_path, starts, n_frames, *, gate=GATE, noise_v=0.0, extra_pulse_s=(), pulses=True, name="run.h5"):
    duration = (starts[-1] if len(starts) else 0.0) + 0.01
    n_samples = int(duration * FS)
    signal = exposure_voltage(
        starts, gate, sample_rate_hz=FS, n_samples=n_samples, filter_delay_samples=DELAY
    )
    if len(extra_pulse_s):  # short spurious pulses (25 us)
        signal += exposure_voltage(
            extra_pulse_s, 25e-6, sample_rate_hz=FS, n_samples=n_samples, filter_delay_samples=DELAY
        )
    if noise_v:
        signal = signal + np.random.default_rng(1).normal(0, noise_v, signal.size)
    path = tmp_path / name
    with RunWriter(path, "forced", view_angle_deg=0.0) as run:
        run.create_frames(2, 2, 12)
        run.append_frames(np.zeros((n_frames, 2, 2), dtype=np.uint16))
        run.set_attrs("camera", frame_rate_hz=RATE, shutter_s=gate, trigger_time_s=0.0)
        if pulses:
            run.write_dataset("daq/exposure_v", signal, "V")
        run.set_attrs("daq", sample_rate_hz=FS, filter_delay_samples=DELAY)
    return path


def test_gate_centre_with_filter_delay_is_sub_sample_exact(tmp_path):
    starts, _, _ = _exposures(50)
    path = _run(tmp_path, starts, 50)
    times, flags = frame_times(path)
    np.testing.assert_allclose(times, starts + GATE / 2, atol=SUB_SAMPLE, rtol=0)
    assert not flags.any()
    # without the filter-delay correction the times would be 0.75 ms late
    with open_run(path) as f:
        centres, threshold = gate_centres(f["daq/exposure_v"][...])
    assert threshold == pytest.approx(2.5)
    assert centres[0] / FS - times[0] == pytest.approx(DELAY / FS, abs=1e-12)


def test_noisy_pulses_still_within_a_tenth_of_a_sample(tmp_path):
    starts, _, _ = _exposures(400)
    times, _ = frame_times(_run(tmp_path, starts, 400, noise_v=0.05))
    assert np.max(np.abs(times - (starts + GATE / 2))) < 0.1 / FS


def test_dropped_frames_detected_and_reported_in_the_run_file(tmp_path):
    starts, slots, _ = _exposures(20003, ppm=50.0, drop=(100, 101, 5000))
    path = _run(tmp_path, starts, 20000)
    times, flags, report = frame_timing(path)
    assert report.dropped_slots == [100, 101, 5000]
    assert report.n_pulses == 20000 and report.unmatched_frames == 0 and report.extra_pulses == 0
    np.testing.assert_allclose(times, starts + GATE / 2, atol=SUB_SAMPLE, rtol=0)
    assert np.flatnonzero(flags & FLAG_AFTER_GAP).tolist() == [100, 4998]  # frames right after the gaps
    assert report.clock_mismatch_ppm == pytest.approx(-50.0, abs=0.5)  # camera fast -> shorter period
    write_frame_timing(path, times, flags, report)
    with open_run(path) as f:
        group = f["camera/timing"]
        assert group.attrs["dropped_slots"].tolist() == [100, 101, 5000]
        assert "3 dropped slots" in group.attrs["summary"]
        np.testing.assert_array_equal(group["flags"][:], flags)
        assert group["frame_time_s"].attrs["clock"] == "daq"
    write_frame_timing(path, times, flags, report)  # rewriting replaces the group


def test_drift_makes_the_fallback_wander_but_not_the_pulses(tmp_path):
    starts, _, _ = _exposures(20000, ppm=50.0, t0=0.0)
    times, _ = frame_times(_run(tmp_path, starts, 20000, name="pulses.h5"))
    fallback, flags = frame_times(_run(tmp_path, starts, 20000, pulses=False, name="nopulses.h5"))
    truth = starts + GATE / 2
    assert np.max(np.abs(times - truth)) < SUB_SAMPLE
    assert (flags == FLAG_FALLBACK).all()
    error = fallback - truth
    # 50 ppm over 2 s: 100 us at the end, i.e. one frame period, as the docstring says
    assert error[-1] == pytest.approx(50e-6 * truth[-1], rel=1e-3)
    assert abs(error[0]) < 1e-12


def test_extra_pulse_and_missing_pulses(tmp_path):
    starts, _, _ = _exposures(60)
    gate = 20e-6
    glitch = starts[10] + 38e-6  # a spurious 25 us pulse in the gap after frame 10's gate
    path = _run(tmp_path, starts[:55], 60, gate=gate, extra_pulse_s=[glitch])  # DAQ stopped before the camera
    times, flags, report = frame_timing(path)
    assert report.n_pulses == 56 and report.extra_pulses == 1 and report.unmatched_frames == 5
    assert flags[10] & FLAG_EXTRA_PULSE
    assert (flags[55:] & FLAG_NO_PULSE).all() and not (flags[:55] & FLAG_NO_PULSE).any()
    # a 20 us gate spans one sample: its edges are good to a quarter of a sample (incl. extrapolated frames)
    np.testing.assert_allclose(times, starts + gate / 2, atol=0.25 / FS, rtol=0)


def test_more_pulses_than_frames(tmp_path):
    starts, _, _ = _exposures(30)
    _, _, report = frame_timing(_run(tmp_path, starts, 25))
    assert report.extra_pulses == 5 and not report.ok


@settings(max_examples=20, deadline=None)
@given(
    drops=st.sets(st.integers(1, 280), max_size=6),
    ppm=st.floats(-100.0, 100.0),
    t0=st.floats(0.0, 1e-3),
)
def test_any_dropped_slots_are_found(drops, ppm, t0):
    starts, _, _ = _exposures(300, ppm=ppm, t0=t0, drop=drops)
    n_samples = int((starts[-1] + 0.005) * FS)
    signal = exposure_voltage(
        starts, GATE, sample_rate_hz=FS, n_samples=n_samples, filter_delay_samples=DELAY
    )
    samples, _ = gate_centres(signal)
    times, flags, found = match_pulses((samples - DELAY) / FS, len(starts), 1 / RATE)
    assert found["dropped_slots"] == sorted(drops)
    np.testing.assert_allclose(times, starts + GATE / 2, atol=SUB_SAMPLE, rtol=0)
    assert int(np.count_nonzero(flags & FLAG_AFTER_GAP)) == len({d for d in drops if d - 1 not in drops})
