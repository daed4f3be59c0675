"""The forcing-cycle phase of every frame, and the phase bins.

The reference is a pressure signal (P1 by default) recorded on the same DAQ clock as the camera's
exposure pulses. Its phase is taken from the analytic signal of the band-passed pressure (zero-phase
Butterworth band-pass around the forcing frequency, then the Hilbert transform), so that a pressure
``p(t) = A cos(omega t + phi)`` has phase ``omega t + phi``. The flame sits ``L`` downstream of the
sensor, so the flame's phase is the sensor's plus ``omega L / c`` (docs/conventions.md). A frame whose time falls
where the reference envelope is weak (below ``envelope_threshold`` times the median envelope) has an
ill-defined phase and is left out (and counted).

Bins: ``n_bins`` equal bins whose centres are at ``k * 360 / n_bins`` degrees (bin 0 centred on 0 deg).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from analysis.errors import SignalInputError


@dataclass(frozen=True)
class FramePhases:
    """Phase of each frame and its bin (-1 where the phase is ill-defined)."""

    phase_deg: np.ndarray
    """(frames,) flame phase in [0, 360), NaN where ill-defined."""
    bin_index: np.ndarray
    """(frames,) int, 0..n_bins-1, or -1 for left-out frames."""
    n_bins: int
    counts: np.ndarray
    """(n_bins,) frames per bin."""
    n_ill_defined: int
    """frames left out because the reference envelope was too weak or the frame fell outside the record."""

    @property
    def bin_centres_deg(self) -> np.ndarray:
        return np.arange(self.n_bins) * 360.0 / self.n_bins


def analytic_phase(
    pressure_pa: np.ndarray, sample_rate_hz: float, freq_hz: float, bandwidth_fraction: float = 0.2
) -> tuple[np.ndarray, np.ndarray]:
    """Unwrapped phase (rad) and envelope (Pa) of the pressure band-passed around ``freq_hz``.

    The band is ``freq_hz * (1 +- bandwidth_fraction / 2)``, a 4th-order Butterworth applied forward
    and backward (``sosfiltfilt``, zero phase).
    """
    p = np.asarray(pressure_pa, dtype=np.float64)
    if p.ndim != 1 or p.size < 64:
        raise SignalInputError(f"reference pressure must be 1-D with >= 64 samples, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise SignalInputError("reference pressure holds NaN or infinite samples")
    nyquist = sample_rate_hz / 2.0
    lo, hi = freq_hz * (1 - bandwidth_fraction / 2), freq_hz * (1 + bandwidth_fraction / 2)
    if not 0 < lo < hi < nyquist:
        raise SignalInputError(
            f"freq_hz = {freq_hz:g}: the band {lo:g}..{hi:g} Hz must lie below Nyquist ({nyquist:g} Hz)"
        )
    sos = signal.butter(4, [lo, hi], btype="bandpass", fs=sample_rate_hz, output="sos")
    filtered = signal.sosfiltfilt(sos, p - p.mean())
    analytic = signal.hilbert(filtered)
    return np.unwrap(np.angle(analytic)), np.abs(analytic)


def acoustic_delay_deg(freq_hz: float, distance_mm: float, speed_of_sound_m_s: float) -> float:
    """Phase lag ``omega L / c`` in degrees over ``distance_mm`` from the sensor to the flame."""
    return 360.0 * freq_hz * (distance_mm * 1e-3) / speed_of_sound_m_s


def frame_phases(
    frame_time_s: np.ndarray,
    pressure_pa: np.ndarray,
    sample_rate_hz: float,
    freq_hz: float,
    *,
    n_bins: int = 12,
    pressure_t0_s: float = 0.0,
    phase_offset_deg: float = 0.0,
    envelope_threshold: float = 0.3,
    edge_cycles: float = 5.0,
) -> FramePhases:
    """Phase and bin of every frame from a reference pressure on the same clock.

    Parameters
    ----------
    frame_time_s:
        (frames,) frame times (centre of the intensifier gate), on the DAQ clock.
    pressure_pa:
        (samples,) reference pressure. Sample ``i`` was taken at ``pressure_t0_s + i / sample_rate_hz``
        (correct any DAQ filter delay in ``pressure_t0_s``).
    freq_hz:
        Forcing frequency.
    phase_offset_deg:
        Added to the sensor phase, e.g. :func:`acoustic_delay_deg` to get the flame's phase.
    envelope_threshold:
        Frames where the envelope is below this fraction of its median are left out.
    edge_cycles:
        Frames within this many cycles of the record's ends are left out (filter edge effects).
    """
    if n_bins < 1:
        raise SignalInputError(f"n_bins = {n_bins}: must be at least 1")
    times = np.asarray(frame_time_s, dtype=np.float64)
    phase_rad, envelope = analytic_phase(pressure_pa, sample_rate_hz, freq_hz)
    t = pressure_t0_s + np.arange(phase_rad.size) / sample_rate_hz
    margin = edge_cycles / freq_hz
    inside = (times >= t[0] + margin) & (times <= t[-1] - margin)
    if not inside.any():
        raise SignalInputError(
            f"no frame time lies inside the pressure record ({t[0]:.4f}..{t[-1]:.4f} s, less {margin:.4f} s at "
            f"each end): the pressure is shorter than the frames or on another clock"
        )
    phase = np.interp(times, t, phase_rad)
    env = np.interp(times, t, envelope)
    good = inside & (env >= envelope_threshold * np.median(envelope))
    phase_deg = np.where(good, np.mod(np.degrees(phase) + phase_offset_deg, 360.0), np.nan)
    width = 360.0 / n_bins
    bins = np.full(times.shape, -1, dtype=np.int64)
    bins[good] = np.floor(np.mod(phase_deg[good] + width / 2, 360.0) / width).astype(np.int64) % n_bins
    counts = np.bincount(bins[good], minlength=n_bins)
    return FramePhases(phase_deg, bins, n_bins, counts, int((~good).sum()))
