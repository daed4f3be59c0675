"""The forcing-cycle phase and bin of every frame of a forced run.

Frame times come from the camera's exposure pulses on the DAQ clock (:func:`frame_times`), so a
camera clock that drifts against the DAQ does not matter. The DAQ delays every channel by its filter
delay: pressure sample ``k`` shows the input at ``(k - filter_delay_samples) / sample_rate_hz``, so
the pressure's time origin is ``-filter_delay_samples / sample_rate_hz``.

Reference (``phase.reference``):

- ``pressure``: the analytic phase of the band-passed reference sensor (:func:`frame_phases`);
- ``drive_fit``: ``omega t - phi`` of the sinusoid ``A cos(omega t - phi)`` fitted to the whole record
  at the forcing frequency (steadier, but blind to phase wander of the mode).

Either way the flame's phase is the sensor's plus the acoustic delay ``omega L / c`` (and
``extra_offset_deg``). With ``nodal_bins > 1`` every frame also gets the bin of the nodal-line angle
(mode analysis per interval, interpolated at the frame time, axial, 0..180 deg); the combined bin is
``phase_bin * nodal_bins + nodal_bin``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis.frame_times import frame_timing
from analysis.modes import ModeAnalysis, analyse_mode
from analysis.phase import FramePhases, acoustic_delay_deg, frame_phases
from foundation.errors import RunFileError
from foundation.run_reader import EXPOSURE, RunPressure, RunReader
from reconstruction.pipeline.config import PhaseSection
from reconstruction.pipeline.errors import ViewSkipped


@dataclass(frozen=True)
class ViewPhases:
    """Phases, bins and mode analysis of one forced run."""

    phases: FramePhases
    bin_index: np.ndarray
    """(frames,) combined bin (phase x nodal), -1 where ill-defined."""
    n_bins: int
    """Combined bins: ``phase.bins * phase.nodal_bins``."""
    freq_hz: float
    delay_deg: float
    frame_time_s: np.ndarray
    timing: str
    mode: ModeAnalysis
    pressure_t0_s: float
    pressure: RunPressure
    """The run's pressures the phases come from."""


def run_pressure(run: RunReader) -> RunPressure:
    """The forced run's pressures, its frames and pulses checked; a missing or mis-stated one skips the view."""
    try:
        run.frames()
        run.dataset(EXPOSURE, units="V", ndim=1)
        return run.pressure()
    except RunFileError as exc:
        raise ViewSkipped(str(exc)) from None


def run_phases(run: RunReader, cfg: PhaseSection, source: str) -> ViewPhases:
    """Phase and bin of every frame of the open forced run."""
    recorded = run_pressure(run)
    rate, names, angles = recorded.sample_rate_hz, list(recorded.sensor_names), recorded.sensor_angles_deg
    pressure = recorded.pressure_pa
    if cfg.reference_sensor not in names:
        raise ViewSkipped(
            f"{source}: phase.reference_sensor = {cfg.reference_sensor!r} is not among the sensors {names}"
        )
    times, _, report = frame_timing(run.file)
    if report.source != "exposure_pulses":
        raise ViewSkipped(
            f"{source}: no exposure pulses on /daq/exposure_v: frame times would come from the camera clock, "
            "which drifts against the pressure's (see docs/camera.md); refusing to phase-average"
        )
    t0 = recorded.t0_s
    t_end = t0 + recorded.duration_s
    if times[-1] > t_end or times[0] < t0:
        raise ViewSkipped(
            f"{source}: the pressure record ({t0:.4f}..{t_end:.4f} s) is shorter than the frames "
            f"({times[0]:.4f}..{times[-1]:.4f} s)"
        )
    freq = cfg.freq_hz
    if freq is None and "freq_hz" in run.group_attrs("forcing"):
        freq = float(run.group_attrs("forcing")["freq_hz"])  # the generator's setting
    mode = analyse_mode(pressure, angles, rate, freq_hz=freq or None)
    freq = freq or mode.freq_hz
    delay = acoustic_delay_deg(freq, cfg.sensor_to_flame_mm, cfg.speed_of_sound_m_s) + cfg.extra_offset_deg
    reference = recorded.sensor(cfg.reference_sensor)
    phases = frame_phases(times, reference, rate, freq, n_bins=cfg.bins, pressure_t0_s=t0,
                          phase_offset_deg=delay, envelope_threshold=cfg.envelope_threshold,
                          edge_cycles=cfg.edge_cycles)  # fmt: skip
    if cfg.reference == "drive_fit":
        phases = _drive_fit_phases(phases, times, reference, rate, freq, t0, delay, cfg.bins)
    bins = phases.bin_index
    if cfg.nodal_bins > 1:
        bins = _with_nodal_bins(bins, times, mode, t0, cfg.nodal_bins)
    return ViewPhases(phases, bins, cfg.bins * cfg.nodal_bins, freq, delay, times,
                      report.source, mode, t0, recorded)  # fmt: skip


def _drive_fit_phases(analytic: FramePhases, times, reference, rate, freq, t0, delay, n_bins) -> FramePhases:
    """Phases from one sinusoid at ``freq`` fitted to the whole record (frames kept as ``analytic``)."""
    t = t0 + np.arange(reference.size) / rate
    w = 2 * np.pi * freq
    basis = np.stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)], axis=1)
    (_, a, b), *_ = np.linalg.lstsq(basis, reference, rcond=None)
    keep = analytic.bin_index >= 0  # the same frames as the analytic phase (record edges, weak envelope)
    phase = np.where(keep, np.mod(np.degrees(w * times - np.arctan2(b, a)) + delay, 360.0), np.nan)
    width = 360.0 / n_bins
    bins = np.full(times.shape, -1, dtype=np.int64)
    bins[keep] = np.floor(np.mod(phase[keep] + width / 2, 360.0) / width).astype(np.int64) % n_bins
    return FramePhases(phase, bins, n_bins, np.bincount(bins[keep], minlength=n_bins), int((~keep).sum()))


def _with_nodal_bins(phase_bins, times, mode: ModeAnalysis, t0: float, nodal_bins: int) -> np.ndarray:
    doubled = np.radians(2 * mode.nodal_angle_series_deg)
    defined = np.isfinite(doubled)
    if defined.sum() < 2:
        raise ViewSkipped("nodal-line binning: the nodal line is undefined (a pure spin has none)")
    unwrapped = np.unwrap(doubled[defined])
    angle = np.mod(np.degrees(np.interp(times, t0 + mode.time_s[defined], unwrapped)) / 2, 180.0)
    nodal = np.floor(angle / (180.0 / nodal_bins)).astype(np.int64) % nodal_bins
    return np.where(phase_bins >= 0, phase_bins * nodal_bins + nodal, -1)
