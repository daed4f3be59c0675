"""The simulated flame: the OH* field of a bluff-body V-flame and its response to the azimuthal mode.

Mean field (:class:`VFlame`): a hollow conical sheet (the time-averaged flame brush) anchored on the rim
of the 13 mm bluff body at the dump plane and opening downstream, evaluated by
:class:`reconstruction.phantoms.ConicalSheetPhantom` (sheet radius ``r_c(s) = 6.5 mm + s tan(alpha)``,
Gaussian across the sheet, ``sin^2`` envelope along it), but not thresholded, so that it is smooth and
every perturbation below stays inside its support. ``base_mm`` and ``axis`` move and tilt it (an
off-centre or tilted bluff body).

Forced response (ours, documented; a linear flame response with convective delay): the flame at time
``t`` responds to the complex pressure ``P`` and azimuthal acoustic velocity ``U`` (in pressure units,
``rho c u``, positive ACW = +X at the investigated burner) that :class:`FlameAcoustics` takes from
:class:`sim.annulus.AnnulusAcoustics`:

    E(x, t) = E0(x) [1 + m_q Re{z_q(t) e^{i kappa_q s}} + m_t xi(x) Re{z_t(t) e^{i kappa_t s}}]

- ``z_q = sat(P) e^{-i omega t} e^{i lag_q}``: the heat release follows the pressure at the flame
  (``sat(c) = c / |c| tanh(|c| / saturation_pa)``: the response saturates, so the field stays > 0);
- ``z_t = sat(U) e^{-i omega t} e^{i lag_t}``: the transverse velocity makes the two sides of the flame
  respond in opposite senses, ``xi = -(x . e_x) / r_c(s)`` clipped to +-1, strongest on the side the
  wave comes from, fading along the sheet (``transverse_decay_mm``): the ACW spinning component (``U = P``) hits the flame from the negative X side (the
  thesis's observation, 5.4.3). A standing mode has ``U = 0`` at its pressure antinode (symmetric
  response) and ``P = 0`` at its node (only the asymmetric response), so the flame varies with the
  nodal-line orientation as the mode turns;
- ``e^{i kappa_t s}`` with ``kappa_t = 2 pi f / convection_speed_m_s``: the transverse disturbance is
  convected along the sheet, so it is a travelling wrinkle, not a uniform flicker; the heat-release
  modulation travels faster (``heat_release_speed_m_s``), so the total heat release varies over the
  cycle as the thesis saw (5.4.3).

So the field is a first-order Fourier series in the forcing phase whose coefficients depend on the
nodal-line orientation: ``E = B0 + c1 B1 + c2 B2 + c3 B3 + c4 B4`` with five fixed basis fields
(:meth:`VFlame.basis`) and four coefficients per instant, ``(Re z_q, Im z_q, Re z_t, Im z_t)``. Images
are linear in the field, so the simulated camera renders the five basis fields once per view and
combines them per frame (exact, any phase, any nodal angle), and the truth for a phase bin is the field
of the mean coefficients of its frames (exact; :func:`phase_bin_truth`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from reconstruction.grid import Grid
from reconstruction.phantoms import ConicalSheetPhantom
from sim.annulus import AnnulusAcoustics, FixedMode, envelopes

N_BASIS = 5
"""Basis fields: the mean, then heat release (cos, sin) and transverse response (cos, sin)."""


@dataclass(frozen=True)
class VFlame:
    """A bluff-body V-flame and the gains of its forced response (see the module docstring)."""

    bluff_body_diameter_mm: float = 13.0
    half_angle_deg: float = 12.0
    thickness_mm: float = 2.0
    length_mm: float = 40.0
    base_mm: tuple[float, float, float] = (0.0, 0.5, 0.0)
    axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    heat_release_gain: float = 0.25
    """``m_q``: fractional heat-release modulation at saturated pressure."""
    transverse_gain: float = 0.6
    """``m_t``: fractional antisymmetric modulation at saturated transverse velocity."""
    saturation_pa: float = 300.0
    lag_q_deg: float = 45.0
    lag_t_deg: float = 90.0
    convection_speed_m_s: float = 30.0
    """Speed at which the transverse disturbance travels along the sheet (faster than the
    18 m/s bulk velocity: the burnt gas accelerates)."""
    transverse_decay_mm: float = 15.0
    """The transverse response fades along the sheet as ``exp(-s / transverse_decay_mm)``: the wave acts
    most on the flame's root (the thesis saw the lower brush on the negative X side roll up)."""
    heat_release_speed_m_s: float = 60.0
    """Phase speed of the heat-release modulation along the sheet (faster than the flow: the supply of
    reactants is modulated nearly at once along the flame, so the total heat release varies)."""
    cutoff: float = 0.01
    """The mean field is set to zero below this (so it has a compact support that renders fast)."""

    def __post_init__(self) -> None:
        for name in ("bluff_body_diameter_mm", "thickness_mm", "length_mm", "saturation_pa",
                     "convection_speed_m_s", "heat_release_speed_m_s", "transverse_decay_mm"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ValueError(f"VFlame.{name} = {getattr(self, name)!r}: must be > 0")
        if not 0 <= self.half_angle_deg < 80:
            raise ValueError(f"VFlame.half_angle_deg = {self.half_angle_deg!r}: allowed 0..80")
        if (
            self.heat_release_gain + self.transverse_gain >= 1
            or min(self.heat_release_gain, self.transverse_gain) < 0
        ):
            raise ValueError(
                f"VFlame gains {self.heat_release_gain} + {self.transverse_gain}: each >= 0, sum < 1 "
                "(the field must stay positive)"
            )

    # -- geometry ----------------------------------------------------------------------------------
    def _frame(self, points_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Axial coordinate s, radius r and the across-X coordinate of points (N, 3)."""
        p = np.asarray(points_mm, dtype=np.float64) - np.asarray(self.base_mm)
        axis = np.asarray(self.axis, dtype=np.float64)
        axis = axis / np.linalg.norm(axis)
        s = p @ axis
        radial = p - s[:, None] * axis
        ex = np.array([1.0, 0.0, 0.0]) - axis[0] * axis  # global X made perpendicular to the axis
        ex /= np.linalg.norm(ex)
        return s, np.linalg.norm(radial, axis=1), radial @ ex

    def sheet_radius_mm(self, s_mm: np.ndarray) -> np.ndarray:
        return self.bluff_body_diameter_mm / 2 + np.asarray(s_mm) * np.tan(np.radians(self.half_angle_deg))

    @property
    def sheet(self) -> ConicalSheetPhantom:
        """The mean flame brush as the reconstruction's conical-sheet phantom (one formula for both)."""
        return ConicalSheetPhantom(
            base_radius_mm=self.bluff_body_diameter_mm / 2, half_angle_deg=self.half_angle_deg,
            thickness_mm=self.thickness_mm, length_mm=self.length_mm, base_mm=self.base_mm, axis=self.axis,
            axis_clear_mm=0.0, threshold=0.0,
        )  # fmt: skip

    def mean(self, points_mm: np.ndarray) -> np.ndarray:
        """The mean OH* field (peak about 1) at points (N, 3) mm."""
        value = self.sheet.evaluate(points_mm)
        return np.where(value < self.cutoff, 0.0, value)

    def basis_at(self, points_mm: np.ndarray, freq_hz: float) -> np.ndarray:
        """The five basis fields (5, N) at points: ``E = B0 + sum_k c_k B_k``."""
        s, _, x = self._frame(points_mm)
        e0 = self.mean(points_mm)
        s = np.clip(s, 0.0, None)
        phase_q = 2 * np.pi * freq_hz / (self.heat_release_speed_m_s * 1e3) * s
        phase_t = 2 * np.pi * freq_hz / (self.convection_speed_m_s * 1e3) * s
        xi = np.clip(-x / self.sheet_radius_mm(s), -1.0, 1.0)
        mq = self.heat_release_gain * e0
        mt = self.transverse_gain * xi * np.exp(-s / self.transverse_decay_mm) * e0
        # Re{z e^{i phase}} = Re z cos(phase) - Im z sin(phase)
        return np.stack([e0, mq * np.cos(phase_q), -mq * np.sin(phase_q), mt * np.cos(phase_t),
                         -mt * np.sin(phase_t)])  # fmt: skip

    def basis(self, grid: Grid, freq_hz: float) -> np.ndarray:
        """The basis fields on ``grid``: float32 ``(5, nx, ny, nz)``."""
        x, y, z = grid.centres_mm()
        points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
        support = self.mean(points) > 0  # every basis field vanishes where the mean does
        out = np.zeros((N_BASIS, points.shape[0]), np.float32)
        out[:, support] = self.basis_at(points[support], freq_hz)
        return out.reshape(N_BASIS, *grid.shape)

    def volume(self, grid: Grid, coefficients: Sequence[float], freq_hz: float) -> np.ndarray:
        """The true field on ``grid`` for one set of four coefficients (float32 ``[ix, iy, iz]``)."""
        return combine(self.basis(grid, freq_hz), coefficients)

    # -- the coupling to the acoustics ----------------------------------------------------------
    def coefficients(self, pressure: np.ndarray, velocity: np.ndarray, phase_rad: np.ndarray) -> np.ndarray:
        """``(n, 4)`` coefficients from the complex pressure and velocity envelopes (Pa) at the flame and
        the forcing phase ``omega t`` (``p = Re{P e^{-i omega t}}``)."""
        rot = np.exp(-1j * np.asarray(phase_rad, dtype=np.float64))
        zq = (
            _saturate(np.asarray(pressure), self.saturation_pa)
            * rot
            * np.exp(1j * np.radians(self.lag_q_deg))
        )
        zt = (
            _saturate(np.asarray(velocity), self.saturation_pa)
            * rot
            * np.exp(1j * np.radians(self.lag_t_deg))
        )
        return np.stack([zq.real, zq.imag, zt.real, zt.imag], axis=-1).reshape(-1, 4)


def _saturate(c: np.ndarray, scale: float) -> np.ndarray:
    magnitude = np.abs(c)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(magnitude > 0, c / magnitude * np.tanh(magnitude / scale), 0.0)


def combine(basis: np.ndarray, coefficients: Sequence[float]) -> np.ndarray:
    """``B0 + sum_k c_k B_k`` for one set of four coefficients (basis ``(5, ...)``)."""
    c = np.asarray(coefficients, dtype=np.float32).reshape(N_BASIS - 1)
    return basis[0] + np.tensordot(c, basis[1:], axes=1)


class FlameAcoustics:
    """The acoustic field at the investigated flame, from :class:`AnnulusAcoustics` (or a :class:`FixedMode`).

    With the mode ``p(theta, t) = Re{(a+ e^{i theta} e^{-i Phi} + a- e^{-i theta} e^{i Phi}) e^{-i omega t}}``
    the pressure at the flame's azimuth is ``P = a+ e^{i theta_f} e^{-i Phi} + a- e^{-i theta_f} e^{i Phi}``
    and the azimuthal velocity (``rho c u``, ACW positive: each travelling wave carries ``u = +-p / rho c``)
    ``U = a+ e^{i theta_f} e^{-i Phi} - a- e^{-i theta_f} e^{i Phi}``. The strongest forcing frequency is
    used. ``Phi`` is the nodal-line drift of the acoustics model.
    """

    def __init__(self, acoustics: AnnulusAcoustics | FixedMode, flame_azimuth_deg: float = 0.0) -> None:
        self.acoustics = acoustics
        self.flame_azimuth_deg = float(flame_azimuth_deg)

    def strongest_wave(self) -> tuple[float, complex, complex]:
        """``(freq_hz, a+, a-)`` of the strongest forcing frequency (``(0, 0, 0)`` when unforced)."""
        waves = self.acoustics.waves()
        if not waves:
            return 0.0, 0j, 0j
        return max(waves, key=lambda w: abs(w[1]) + abs(w[2]))

    def at(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``(P, U, freq_hz)`` at the flame at ``times_s``."""
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        freq, a_plus, a_minus = self.strongest_wave()
        if freq == 0.0:
            return np.zeros(t.shape, complex), np.zeros(t.shape, complex), 0.0
        p, u = envelopes(a_plus, a_minus, self.flame_azimuth_deg, self.acoustics.nodal_drift_angle_rad(t))
        return p, u, float(freq)

    def phase_rad(self, times_s: np.ndarray) -> np.ndarray:
        """Phase of the pressure at the flame (``p = |P| cos(phase)``), in [0, 2 pi)."""
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        p, _, freq = self.at(t)
        return np.mod(2 * np.pi * freq * t - np.angle(p), 2 * np.pi)


def state_coefficients(
    flame: VFlame,
    phase_rad: np.ndarray | float,
    a_plus: complex,
    a_minus: complex,
    nodal_angle_rad: np.ndarray | float = 0.0,
    azimuth_deg: float = 0.0,
) -> np.ndarray:
    """Coefficients ``(n, 4)`` of the flame at pressure phase ``phase_rad`` (``p = |P| cos phase``) for the
    mode ``(a+, a-)`` turned by ``nodal_angle_rad``: the true field at any phase and nodal orientation."""
    p, u = envelopes(a_plus, a_minus, azimuth_deg, nodal_angle_rad)
    omega_t = np.asarray(phase_rad, dtype=np.float64) + np.angle(p)
    return flame.coefficients(p, u, omega_t)


def phase_bin_truth(
    basis: np.ndarray,
    coefficients: np.ndarray,
    frame_phases_rad: np.ndarray,
    bin_lo_rad: float,
    bin_hi_rad: float,
) -> np.ndarray:
    """The truth for a phase bin: the mean of the true field over the frames whose phase is in the bin.

    ``basis`` from :meth:`VFlame.basis`; ``coefficients (n, 4)`` of each frame (from the frames' times
    through :meth:`sim.flame_camera.FlameFrames.coefficients`, or :func:`state_coefficients`); ``frame_phases_rad (n,)``
    the phase each frame is binned by; the bin ``[lo, hi)`` wraps at 2 pi (``lo > hi`` crosses zero).
    The field is linear in the coefficients, so the mean field is the field of the mean coefficients.
    """
    phases = np.mod(np.asarray(frame_phases_rad, dtype=np.float64), 2 * np.pi)
    lo, hi = np.mod(bin_lo_rad, 2 * np.pi), np.mod(bin_hi_rad, 2 * np.pi)
    inside = (phases >= lo) & (phases < hi) if lo < hi else (phases >= lo) | (phases < hi)
    if not inside.any():
        raise ValueError(
            f"no frame has its phase in the bin [{np.degrees(lo):.1f}, {np.degrees(hi):.1f}) deg"
        )
    c = np.asarray(coefficients, dtype=np.float64).reshape(-1, N_BASIS - 1)
    return combine(basis, c[inside].mean(axis=0))
