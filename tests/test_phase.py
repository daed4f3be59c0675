"""Frame phase from a reference pressure, and streaming bin means."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from analysis.errors import SignalInputError
from analysis.phase import acoustic_delay_deg, frame_phases
from reconstruction.averaging import stream_bin_means

FS = 51200.0
F = 955.0


def _pressure(duration_s=0.5, phi0_deg=0.0, amp=400.0, noise=0.0, seed=0):
    t = np.arange(int(duration_s * FS)) / FS
    rng = np.random.default_rng(seed)
    return t, amp * np.cos(2 * np.pi * F * t + np.radians(phi0_deg)) + noise * amp * rng.standard_normal(
        t.size
    )


def _circular_error_deg(a, b):
    return np.abs((a - b + 180.0) % 360.0 - 180.0)


@pytest.mark.parametrize("phi0_deg", [0.0, 37.0, 179.0, 350.0])
def test_known_sinusoid_gives_its_phase(phi0_deg):
    t, p = _pressure(phi0_deg=phi0_deg, noise=0.05)
    frames = np.linspace(0.02, 0.48, 2000)
    result = frame_phases(frames, p, FS, F)
    truth = np.mod(360.0 * F * frames + phi0_deg, 360.0)
    assert np.nanmax(_circular_error_deg(result.phase_deg, truth)) < 2.0
    assert result.n_ill_defined == 0 and result.counts.sum() == 2000


def test_bins_wrap_around_zero():
    t, p = _pressure()
    period = 1.0 / F
    # frames just before and just after a cycle start: phases 355 and 5 deg both belong to bin 0
    base = 200 * period
    frames = np.array([base - period * 5 / 360, base + period * 5 / 360, base + period * 0.5])
    result = frame_phases(frames, p, FS, F, n_bins=12)
    assert result.bin_index.tolist() == [0, 0, 6]
    np.testing.assert_allclose(result.bin_centres_deg[:3], [0.0, 30.0, 60.0])


def test_filter_delay_and_acoustic_delay_are_applied():
    t, p = _pressure()
    delay_samples = 38.4
    # the DAQ delays its data: sample i was taken at (i - delay) / fs
    p_delayed = np.interp(t - delay_samples / FS, t, p)
    frames = np.linspace(0.05, 0.45, 500)
    shift = acoustic_delay_deg(F, 45.0, 347.0)
    assert shift == pytest.approx(44.6, abs=0.1)
    result = frame_phases(frames, p_delayed, FS, F, pressure_t0_s=-delay_samples / FS, phase_offset_deg=shift)
    truth = np.mod(360.0 * F * frames + shift, 360.0)
    assert np.nanmax(_circular_error_deg(result.phase_deg, truth)) < 1.0


def test_camera_clock_drift_is_followed_when_frame_times_are_on_the_daq_clock():
    t, p = _pressure(duration_s=1.0)
    nominal = np.arange(9000) / 10000.0 + 0.02
    drifted = nominal * (1 + 50e-6)  # what the frames really were, measured by the DAQ
    result = frame_phases(drifted, p, FS, F)
    truth = np.mod(360.0 * F * drifted, 360.0)
    assert np.nanmax(_circular_error_deg(result.phase_deg, truth)) < 1.0
    naive = np.mod(360.0 * F * nominal, 360.0)  # what trusting the nominal rate would give at the end
    assert _circular_error_deg(naive[-1], truth[-1]) > 10.0


def test_weak_envelope_frames_are_left_out_and_counted():
    t, p = _pressure()
    p = p * np.where((t > 0.2) & (t < 0.3), 0.01, 1.0)
    frames = np.linspace(0.05, 0.45, 400)
    result = frame_phases(frames, p, FS, F)
    weak = (frames > 0.21) & (frames < 0.29)
    assert np.all(result.bin_index[weak] == -1) and np.all(np.isnan(result.phase_deg[weak]))
    assert result.n_ill_defined >= weak.sum()
    assert result.counts.sum() == 400 - result.n_ill_defined


def test_pressure_shorter_than_frames_is_an_error():
    t, p = _pressure(duration_s=0.1)
    with pytest.raises(SignalInputError, match="no frame time lies inside the pressure record"):
        frame_phases(np.linspace(0.5, 1.0, 10), p, FS, F)
    with pytest.raises(SignalInputError, match="below Nyquist"):
        frame_phases(np.linspace(0.01, 0.09, 10), p, 1000.0, F)


def test_stream_bin_means_match_in_memory_reference(tmp_path):
    rng = np.random.default_rng(3)
    frames = rng.integers(0, 4096, size=(301, 12, 17), dtype=np.uint16)
    bins = rng.integers(-1, 5, size=301)
    path = tmp_path / "f.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("frames", data=frames, chunks=(1, 12, 17))
    with h5py.File(path, "r") as f:
        result = stream_bin_means(f["frames"], bins, n_bins=5, chunk_frames=32)
    for k in range(5):
        np.testing.assert_allclose(result.bin_means[k], frames[bins == k].mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(result.mean, frames[bins >= 0].mean(axis=0), rtol=1e-12)
    assert result.counts.tolist() == [int((bins == k).sum()) for k in range(5)]
    again = stream_bin_means(frames, bins, n_bins=5, chunk_frames=100)
    assert again.checksum == result.checksum  # independent of chunking
    frames[7, 0, 0] ^= 1
    assert stream_bin_means(frames, bins, n_bins=5).checksum != result.checksum


def test_stream_bin_means_refuses_bad_bins():
    with pytest.raises(SignalInputError, match="bin_index values"):
        stream_bin_means(np.zeros((3, 2, 2)), np.array([0, 1, 5]), n_bins=2)
    with pytest.raises(SignalInputError, match="bin_index has 3 entries for 4 frames"):
        stream_bin_means(np.zeros((4, 2, 2)), np.array([0, 1, 1]), n_bins=2)


def test_checksum_matches_the_plain_numpy_definition():
    from reconstruction.averaging import frames_checksum

    frames = np.random.default_rng(5).integers(0, 4096, size=(40, 6, 7), dtype=np.uint16)
    assert stream_bin_means(frames, chunk_frames=9).checksum == frames_checksum(frames)
    swapped = frames[[1, 0, *range(2, 40)]]
    assert frames_checksum(swapped) != frames_checksum(frames)  # frame order matters
