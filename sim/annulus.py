"""Simulated annulus acoustics: the first azimuthal mode forced by the speakers.

The physics lives in :class:`AnnulusAcoustics`, a small logic object with no device code (the
TGA1244 emulator and the rig model feed it drives; the DAQ simulator samples it). Time is always passed
in (seconds of the injected clock); every random choice comes from the rig's seed.

Model (time dependence ``e^{-i omega t}``, azimuth ACW from above; see ``docs/forcing-tuning.md``):

- A channel set to ``V`` Vpp, phase ``phi`` and frequency ``f`` drives each speaker it feeds with the
  phasor ``d = S tanh(V / S) e^{-i phi}``: the speaker compresses (saturates) towards ``S`` Vpp, and a
  positive generator phase advances the signal, which with ``e^{-i omega t}`` is a factor ``e^{-i phi}``.
- Speaker j at azimuth ``psi_j`` excites a standing pattern ``cos(theta - psi_j)``, i.e. equal parts
  of the ACW wave (factor ``e^{-i psi_j}``) and the CW wave (``e^{+i psi_j}``), through its complex
  response ``h_j`` (a seeded gain error up to +-``speaker_gain_error_fraction`` and phase error up to
  +-``speaker_phase_error_deg``), the mode's resonance ``R(f) = 1 / (Q (1 - (f/f0)^2) - i f/f0)``
  (1 at resonance, in quadrature) and the wave gains ``g+`` and ``g-``:
  ``a+ = K g+ R sum_j h_j d_j e^{-i psi_j}``, ``a- = K g- R sum_j h_j d_j e^{+i psi_j}`` with
  ``K = pa_per_vpp``.
- Hot (flame burning), every speaker's response is multiplied by its own factor (configured, plus a
  small seeded scatter), the resonance moves and the ACW and CW gains change differently. A pair in
  anti-phase on diametrically opposite speakers always makes a standing wave, so a setting tuned cold to
  a pure spin keeps |a-| = 0 only while the pairs keep their cold balance; the default hot factors give
  the thesis's SR = 1 -> about 0.3 (5.4.1).
- The nodal line turns: ``a+ -> a+ e^{-i Phi(t)}``, ``a- -> a- e^{+i Phi(t)}``, so the nodal line's
  angle grows as ``Phi`` and ``arg(a-/a+)`` twice as fast. ``dPhi/dt`` is a random walk about the mean
  rate (Ornstein-Uhlenbeck: standard deviation ``nodal_rate_std_rad_s``, correlation time
  ``nodal_rate_correlation_s``); the thesis measured 29.4-32.9 rad/s.
- Each sensor sees ``p_k(t) = Re{(a+ e^{-i Phi} e^{i theta_k} + a- e^{i Phi} e^{-i theta_k}) e^{-i omega t}}``
  plus white noise; :meth:`AnnulusAcoustics.volts` passes it through the Kulite chain
  ``v = zero + gain * sensitivity * p`` with, optionally, one sensor whose real sensitivity and phase
  differ from its configuration (the thesis's mis-calibrated sensor).

The acoustic response to a new drive is immediate (the mode's time constant, Q / (pi f0) ~ 3 ms, is
short against any settling wait).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import lfilter

from foundation.config.acoustics_sim import AcousticsSim
from foundation.config.pressure import Sensor
from foundation.config.rig import RigConfig
from foundation.errors import ConfigError

# Independent random streams derived from the rig seed.
_STREAM_ERRORS, _STREAM_HOT, _STREAM_DRIFT, _STREAM_NOISE = 1, 2, 3, 4


@dataclass(frozen=True)
class ChannelDrive:
    """What one generator channel sends to the amplifier (real Vpp at the amplifier input)."""

    amplitude_vpp: float = 0.0
    phase_deg: float = 0.0
    freq_hz: float = 1000.0
    on: bool = False


class NodalDrift:
    """Angle ``Phi(t)`` of the nodal line: integral of a rate wandering about its mean.

    Generated lazily on a grid of ``step_s`` from ``origin_s`` (the clock's zero), forward and backward,
    each direction from its own random stream, so any time (in any order) gets the same value, and the
    path is a function of the seed and the time alone: another process with the same seed regenerates it
    (the truth of a recorded campaign, ``ctc/sim_truth.py``). Linear interpolation between grid points.
    """

    def __init__(
        self,
        mean_rate_rad_s: float,
        rate_std_rad_s: float,
        correlation_s: float,
        rng: np.random.Generator,
        step_s: float = 0.005,
        origin_s: float = 0.0,
    ) -> None:
        self.mean_rate_rad_s = float(mean_rate_rad_s)
        self._std = float(rate_std_rad_s)
        self._rho = float(np.exp(-step_s / correlation_s))
        self._step_s = float(step_s)
        self._origin_s = float(origin_s)
        start = self.mean_rate_rad_s + self._std * rng.standard_normal()
        self._fwd_rng, self._bwd_rng = rng.spawn(2)
        # index 0 is the origin; _fwd[n] at origin + n step, _bwd[n] at origin - n step
        self._fwd_rate = self._bwd_rate = np.array([start])
        self._fwd_angle = self._bwd_angle = np.array([0.0])

    def _extend(
        self, rate: np.ndarray, angle: np.ndarray, count: int, sign: float, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Grow one direction's grid to at least ``count`` points (the stream's draws do not depend on how
        the growth is split)."""
        if rate.size >= count:
            return rate, angle
        new = max(count - rate.size, 2048)
        noise = rng.standard_normal(new) * self._std * np.sqrt(1.0 - self._rho**2)
        last = rate[-1] - self.mean_rate_rad_s
        wander, _ = lfilter([1.0], [1.0, -self._rho], noise, zi=[self._rho * last])
        new_rate = self.mean_rate_rad_s + wander
        mid = 0.5 * (np.concatenate([rate[-1:], new_rate[:-1]]) + new_rate)
        new_angle = angle[-1] + sign * np.cumsum(mid) * self._step_s
        return np.concatenate([rate, new_rate]), np.concatenate([angle, new_angle])

    def angle_rad(self, t_s: np.ndarray) -> np.ndarray:
        """``Phi`` at the times ``t_s`` (s of the injected clock)."""
        t = np.asarray(t_s, dtype=float)
        if t.size == 0:
            return np.zeros_like(t)
        u = (t - self._origin_s) / self._step_s
        if u.max() >= 0:
            self._fwd_rate, self._fwd_angle = self._extend(
                self._fwd_rate, self._fwd_angle, int(np.ceil(u.max())) + 2, 1.0, self._fwd_rng
            )
        if u.min() < 0:
            self._bwd_rate, self._bwd_angle = self._extend(
                self._bwd_rate, self._bwd_angle, int(np.ceil(-u.min())) + 2, -1.0, self._bwd_rng
            )
        out = np.empty_like(u)
        ahead = u >= 0
        out[ahead] = np.interp(u[ahead], np.arange(self._fwd_angle.size), self._fwd_angle)
        out[~ahead] = np.interp(-u[~ahead], np.arange(self._bwd_angle.size), self._bwd_angle)
        return out


def envelopes(
    a_plus: complex, a_minus: complex, azimuth_deg: np.ndarray | float, nodal_angle_rad: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Complex pressure ``P`` and azimuthal velocity ``U`` (Pa, ``rho c u``, ACW positive) of the mode
    ``(a+, a-)`` at ``azimuth_deg`` for the nodal angle Phi: ``P = a+ e^{i theta} e^{-i Phi} + a- e^{-i theta}
    e^{i Phi}`` (the pressure at a sensor, or at a flame), ``U`` the same with the CW wave negated."""
    theta = np.radians(azimuth_deg)
    turn = np.exp(1j * np.asarray(nodal_angle_rad, dtype=np.float64))
    acw = a_plus * np.exp(1j * theta) / turn
    cw = a_minus * np.exp(-1j * theta) * turn
    return np.atleast_1d(acw + cw), np.atleast_1d(acw - cw)


def mode_pressures_pa(
    waves: Sequence[tuple[float, complex, complex]],
    azimuths_deg: np.ndarray,
    t_s: np.ndarray,
    nodal_angle_rad: np.ndarray,
    factor: np.ndarray | float = 1.0,
) -> np.ndarray:
    """Pressure (samples, azimuths) Pa of the waves ``(freq_hz, a+, a-)`` at ``azimuths_deg`` and times
    ``t_s``, the mode turned by ``nodal_angle_rad`` (one per time); each azimuth's phasor times ``factor``."""
    t = np.asarray(t_s, dtype=float).reshape(-1)
    azimuths = np.asarray(azimuths_deg, dtype=float).reshape(1, -1)
    out = np.zeros((t.size, azimuths.size))
    turn = np.asarray(nodal_angle_rad, dtype=float).reshape(-1, 1)
    for freq, a_plus, a_minus in waves:
        phasor, _ = envelopes(a_plus, a_minus, azimuths, turn)
        out += np.real(phasor * factor * np.exp(-2j * np.pi * freq * t)[:, None])
    return out


@dataclass(frozen=True)
class FixedMode:
    """A forced mode given by its two waves rather than by speaker drives: ``a+`` and ``a-`` (Pa) at one
    frequency, the nodal line turning at a constant rate. It answers :meth:`waves` and
    :meth:`nodal_drift_angle_rad` as :class:`AnnulusAcoustics` does, so the flame's coupling
    (:class:`sim.flame.FlameAcoustics`) takes either (the synthetic campaign uses this one)."""

    freq_hz: float
    a_plus_pa: complex
    a_minus_pa: complex
    nodal_drift_rad_s: float = 0.0

    def waves(self) -> list[tuple[float, complex, complex]]:
        return [(float(self.freq_hz), complex(self.a_plus_pa), complex(self.a_minus_pa))]

    def nodal_drift_angle_rad(self, t_s: np.ndarray) -> np.ndarray:
        return self.nodal_drift_rad_s * np.asarray(t_s, dtype=np.float64)

    def pressures_pa(self, t_s: np.ndarray, azimuths_deg: Sequence[float]) -> np.ndarray:
        """Noise-free pressure (samples, azimuths) Pa at ``azimuths_deg``."""
        t = np.asarray(t_s, dtype=np.float64).reshape(-1)
        return mode_pressures_pa(self.waves(), np.asarray(azimuths_deg), t, self.nodal_drift_angle_rad(t))


def _uniform(rng: np.random.Generator, half_width: float, n: int) -> np.ndarray:
    return rng.uniform(-half_width, half_width, n) if half_width > 0 else np.zeros(n)


class AnnulusAcoustics:
    """The forced first azimuthal mode and the pressures the sensors see.

    Parameters
    ----------
    params:
        The ``sim.acoustics`` section.
    speaker_azimuths_deg, speaker_channels:
        Azimuth and generator channel of each speaker (``speakers`` section).
    sensors:
        The ``sensors`` section (azimuths and Kulite chain).
    seed:
        Seed of every random choice (speaker errors, drift, noise).
    """

    def __init__(
        self,
        params: AcousticsSim,
        speaker_azimuths_deg: Sequence[float],
        speaker_channels: Sequence[int],
        sensors: Sequence[Sensor],
        seed: int,
    ) -> None:
        n = len(speaker_azimuths_deg)
        for name in ("hot_speaker_gain_factors", "hot_speaker_phase_shift_deg"):
            values = getattr(params, name)
            if len(values) != n:
                raise ConfigError(f"sim.acoustics.{name} = {values}: needs one entry per speaker ({n})")
        if params.miscalibrated_sensor is not None and params.miscalibrated_sensor not in [
            s.name for s in sensors
        ]:
            raise ConfigError(
                f"sim.acoustics.miscalibrated_sensor = {params.miscalibrated_sensor!r}: "
                f"not a sensor name ({', '.join(s.name for s in sensors)})"
            )
        self.params = params
        self.speaker_azimuths_deg = np.asarray(speaker_azimuths_deg, dtype=float)
        self.speaker_channels = tuple(int(c) for c in speaker_channels)
        self.sensors = tuple(sensors)
        self.sensor_angles_deg = np.array([s.azimuth_deg for s in sensors], dtype=float)
        errors = np.random.default_rng([seed, _STREAM_ERRORS])
        self.speaker_gain_errors = _uniform(errors, params.speaker_gain_error_fraction, n)
        self.speaker_phase_errors_deg = _uniform(errors, params.speaker_phase_error_deg, n)
        hot = np.random.default_rng([seed, _STREAM_HOT])
        hot_gain = np.asarray(params.hot_speaker_gain_factors) * (
            1.0 + _uniform(hot, params.hot_speaker_error_fraction, n)
        )
        hot_phase = np.asarray(params.hot_speaker_phase_shift_deg) + _uniform(
            hot, params.hot_speaker_phase_error_deg, n
        )
        self._cold_response = (1.0 + self.speaker_gain_errors) * np.exp(
            1j * np.deg2rad(self.speaker_phase_errors_deg)
        )
        self._hot_response = self._cold_response * hot_gain * np.exp(1j * np.deg2rad(hot_phase))
        self._drift = NodalDrift(
            params.nodal_drift_rad_s,
            params.nodal_rate_std_rad_s,
            params.nodal_rate_correlation_s,
            np.random.default_rng([seed, _STREAM_DRIFT]),
        )
        self._noise = np.random.default_rng([seed, _STREAM_NOISE])
        self._sensor_factor = np.ones(len(sensors), dtype=complex)
        for k, sensor in enumerate(sensors):
            if sensor.name == params.miscalibrated_sensor:
                # a lag of phi delays the signal: Re{c e^{i phi} e^{-i w t}} = Re{c e^{-i w (t - phi / w)}}
                self._sensor_factor[k] = params.miscalibration_gain * np.exp(
                    1j * np.deg2rad(params.miscalibration_phase_deg)
                )
        self._drives = {channel: ChannelDrive() for channel in range(1, 5)}
        self._hot = False
        self._lock = threading.RLock()

    @classmethod
    def from_rig(cls, rig: RigConfig) -> AnnulusAcoustics:
        """The acoustics of a simulated rig (``rig.sim.acoustics``; defaults when the rig has none)."""
        params = rig.sim.acoustics if rig.sim is not None else AcousticsSim()
        seed = rig.sim.seed if rig.sim is not None else 0
        return cls(params, rig.speakers.azimuths_deg, rig.speakers.channels, rig.sensors, seed)

    # -- inputs -----------------------------------------------------------------------------------
    @property
    def hot(self) -> bool:
        """True while the flame burns (the chamber's acoustics change)."""
        with self._lock:
            return self._hot

    @hot.setter
    def hot(self, value: bool) -> None:
        with self._lock:
            self._hot = bool(value)

    def set_drive(
        self, channel: int, amplitude_vpp: float, phase_deg: float, freq_hz: float, on: bool
    ) -> None:
        """Set what generator ``channel`` (1-4) sends: real Vpp at the amplifier input."""
        if channel not in self._drives:
            raise ValueError(f"channel = {channel!r}: the generator has channels 1-4")
        if amplitude_vpp < 0 or freq_hz <= 0:
            raise ValueError(f"amplitude_vpp = {amplitude_vpp!r} must be >= 0 and freq_hz = {freq_hz!r} > 0")
        with self._lock:
            self._drives[channel] = ChannelDrive(
                float(amplitude_vpp), float(phase_deg), float(freq_hz), bool(on)
            )

    def set_drives(self, outputs: Mapping[int, Any]) -> None:
        """Set every channel from generator-emulator outputs: ``{channel: obj}`` where ``obj`` has
        ``amplitude_vpp`` (real Vpp at the amplifier), ``phase_deg``, ``freq_hz`` and ``output_on``.

        Any waveform is taken as its fundamental sine; a DC offset does not reach the speakers.
        """
        for channel, out in outputs.items():
            self.set_drive(channel, out.amplitude_vpp, out.phase_deg, out.freq_hz, out.output_on)

    def drive(self, channel: int) -> ChannelDrive:
        """The current setting of ``channel``."""
        with self._lock:
            return self._drives[channel]

    # -- the mode ---------------------------------------------------------------------------------
    def resonance(self, freq_hz: float, hot: bool | None = None) -> complex:
        """``R(f)``: 1 (in quadrature, i) at the resonance, falling off with quality factor Q."""
        hot = self.hot if hot is None else hot
        f0 = self.params.hot_resonance_hz if hot else self.params.resonance_hz
        r = freq_hz / f0
        return 1.0 / (self.params.quality_factor * (1.0 - r * r) - 1j * r)

    def speaker_responses(self, hot: bool | None = None) -> np.ndarray:
        """Complex response ``h_j`` of each speaker (errors included), cold or hot."""
        hot = self.hot if hot is None else hot
        return (self._hot_response if hot else self._cold_response).copy()

    def waves(self) -> list[tuple[float, complex, complex]]:
        """``(freq_hz, a+, a-)`` per forcing frequency, Pa, before the nodal drift (at Phi = 0)."""
        with self._lock:
            hot, drives = self._hot, dict(self._drives)
        p = self.params
        g_plus, g_minus = (p.hot_acw_gain, p.hot_cw_gain) if hot else (p.acw_gain, p.cw_gain)
        response = self.speaker_responses(hot)
        by_freq: dict[float, list[complex]] = {}
        for j, channel in enumerate(self.speaker_channels):
            d = drives[channel]
            if not d.on or d.amplitude_vpp == 0:
                continue
            v_eff = p.saturation_vpp * np.tanh(d.amplitude_vpp / p.saturation_vpp)
            source = (
                p.pa_per_vpp
                * self.resonance(d.freq_hz, hot)
                * response[j]
                * v_eff
                * np.exp(-1j * np.deg2rad(d.phase_deg))
            )
            psi = np.deg2rad(self.speaker_azimuths_deg[j])
            sums = by_freq.setdefault(d.freq_hz, [0j, 0j])
            sums[0] += g_plus * source * np.exp(-1j * psi)
            sums[1] += g_minus * source * np.exp(1j * psi)
        return [(f, complex(s[0]), complex(s[1])) for f, s in by_freq.items()]

    def nodal_drift_angle_rad(self, t_s: np.ndarray) -> np.ndarray:
        """Angle ``Phi(t)`` by which the mode has turned at the times ``t_s``."""
        with self._lock:
            return self._drift.angle_rad(t_s)

    def _field(self, t_s: np.ndarray, factor: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=float).reshape(-1)
        waves = self.waves()
        turn = self.nodal_drift_angle_rad(t) if waves else np.zeros(t.size)
        out = mode_pressures_pa(waves, self.sensor_angles_deg, t, turn, factor)
        noise = self.params.hot_noise_pa if self.hot else self.params.noise_pa
        if noise > 0:
            with self._lock:
                out += self._noise.normal(0.0, noise, out.shape)
        return out

    def pressures_pa(self, t_s: np.ndarray) -> np.ndarray:
        """Acoustic pressure at each sensor's azimuth, (samples, sensors) Pa, noise included."""
        return self._field(t_s, np.ones_like(self._sensor_factor))

    def volts(self, t_s: np.ndarray) -> np.ndarray:
        """Bridge-amplifier output of each sensor, (samples, sensors) V: ``zero + gain * sensitivity * p``.

        The mis-calibrated sensor (if configured) has a real sensitivity ``miscalibration_gain`` times
        the configured one and lags by ``miscalibration_phase_deg``.
        """
        p = self._field(t_s, self._sensor_factor)
        scale = np.array([s.amplifier_gain * s.sensitivity_mv_per_pa * 1e-3 for s in self.sensors])
        zero = np.array([s.zero_v for s in self.sensors])
        return zero + p * scale

    def volts_by_channel(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`volts` keyed by each sensor's DAQ channel (``"ai0"``...), as a DAQ simulator's source."""
        v = self.volts(t_s)
        shape = np.shape(t_s)
        return {s.channel: v[:, k].reshape(shape) for k, s in enumerate(self.sensors)}
