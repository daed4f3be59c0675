"""Azimuthal mode analysis: two counter-rotating waves fitted to pressures at any sensor layout.

Convention (``docs/forcing-tuning.md``, docs/conventions.md): time dependence ``e^{-i omega t}``, azimuth theta
in degrees anticlockwise (ACW) seen from above. The pressure at sensor k in one interval is fitted as

    p_k(t) = d_k + Re{(a0 + a+ e^{+i theta_k} + a- e^{-i theta_k}) e^{-i omega t}}

by least squares: ``a+`` is the ACW wave, ``a-`` the CW wave (peak Pa), ``a0`` an axisymmetric
(m = 0) part and ``d_k`` each sensor's DC offset. With analytic-signal phasors (``e^{+i omega t}``)
the roles of ``e^{+i theta}`` and ``e^{-i theta}`` swap; this module never uses that convention.

The fit is exact for any layout of three or more distinct azimuths: the per-sensor part is a linear
fit on (1, cos omega t, sin omega t); the spatial part is the weighted least-squares solution for
(a0, a+, a-) with the (cos, sin) Gram matrix as metric, which is the same minimiser as one big
least-squares problem over all samples. The layout's condition number is that of the spatial matrix
``[1, e^{i theta_k}, e^{-i theta_k}]``; a layout whose matrix is singular or too ill-conditioned cannot
separate the waves and is refused (:class:`ModeLayoutError`). Three equally spaced sensors are perfectly
conditioned but alias m = 2 onto m = -1 (and m = -2 onto m = +1); :attr:`ModeAnalysis.aliases` says so.

Derived quantities per interval: spin ratio ``SR = (|a+| - |a-|) / (|a+| + |a-|)``; nodal line (the
pressure-node diameter of the standing part, an axial angle modulo 180 deg) at
``arg(a- / a+) / 2 + 90 deg``, undefined (NaN) when the smaller wave is under 5 % of the larger.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from foundation.errors import CtcError

NODAL_THRESHOLD = 0.05
"""The nodal line is undefined when the smaller wave is below this fraction of the larger."""

DEFAULT_MAX_CONDITION = 100.0
"""Largest condition number of the spatial matrix accepted by default."""

DEFAULT_PERIODS_PER_INTERVAL = 10
"""Default fitting interval, in periods of the mode: short against the nodal drift (30 rad/s)."""


class ModeAnalysisError(CtcError):
    """The pressure records cannot be analysed as asked."""


class ModeLayoutError(ModeAnalysisError):
    """The sensor layout cannot separate the ACW and CW waves."""


@dataclass(frozen=True)
class Quaternion:
    """The quaternion description of the state (Ghirardo & Bothien 2018), per interval.

    ``p(theta, t) = A [cos(theta - theta0) cos(chi) cos(omega t + phi) + sin(theta - theta0) sin(chi)
    sin(omega t + phi)]`` with ``A = sqrt(2 (A+^2 + A-^2))``, nature angle ``chi = arctan(SR)`` in
    [-pi/4, pi/4] (0 standing, +pi/4 pure ACW spin), orientation ``theta0`` (anti-node of the standing
    part, modulo 180 deg) and temporal phase ``phi`` (relative to the record's first sample).
    """

    amplitude_pa: np.ndarray
    nature_angle_rad: np.ndarray
    orientation_deg: np.ndarray
    temporal_phase_rad: np.ndarray


@dataclass(frozen=True)
class SensorCheck:
    """Which sensors do not fit the two-wave model.

    Each sensor's pressure is modelled as ``g_k`` times the two-wave field at its azimuth; the complex
    gains are fitted over all intervals (they are identifiable only when the mode's shape changes over
    the record, e.g. with a drifting nodal line) and referred to the median sensor. A sensor is flagged
    when ``|gain - 1| > gain_tolerance`` or ``|phase_lead_deg| > phase_tolerance_deg``.
    """

    determined: bool
    """False when the record cannot tell a gain error from the mode (a fixed or purely spinning mode)."""
    gain: np.ndarray
    """Amplitude of each sensor relative to the two-wave model (1 = fits)."""
    phase_lead_deg: np.ndarray
    """How far each sensor's signal leads the two-wave model, deg (positive = early)."""
    flagged: tuple[int, ...]
    """Indices (0-based, in column order) of sensors that do not fit."""
    detail: str = ""

    @property
    def gain_correction(self) -> np.ndarray:
        """Factor that brings each sensor's amplitude onto the model (``sensors.gain_correction``)."""
        return 1.0 / self.gain

    @property
    def phase_correction_deg(self) -> np.ndarray:
        """Phase to add to each sensor's signal (``sensors.phase_correction_deg``), deg."""
        return -self.phase_lead_deg


@dataclass(frozen=True)
class ModeAnalysis:
    """Result of :func:`analyse_mode`: record means first, per-interval series after."""

    freq_hz: float
    sample_rate_hz: float
    sensor_angles_deg: np.ndarray
    interval_s: float
    condition_number: float
    aliases: dict[int, int]
    """Azimuthal orders the layout cannot tell apart from a fitted one, e.g. ``{2: -1, -2: 1}``."""
    a_plus_pa: float
    """Mean amplitude of the ACW wave over the intervals, peak Pa (noise bias removed, see below)."""
    a_minus_pa: float
    """Mean amplitude of the CW wave over the intervals, peak Pa."""
    a0_pa: float
    """Mean amplitude of the axisymmetric part, peak Pa."""
    spin_ratio: float
    """Mean of the per-interval spin ratios."""
    amplitude_pa: float
    """``sqrt(A+^2 + A-^2)`` of the mean amplitudes, Pa."""
    nodal_angle_deg: float
    """Axial circular mean of the nodal line in [0, 180) deg; NaN when the smaller wave is < 5 %."""
    nodal_drift_rad_s: float
    """Slope of the unwrapped nodal-line angle, rad/s (positive = ACW); NaN when undefined."""
    time_s: np.ndarray
    """Centre of each interval, s from the first sample."""
    a_plus: np.ndarray
    """Complex ACW phasor per interval, Pa."""
    a_minus: np.ndarray
    """Complex CW phasor per interval, Pa."""
    a0: np.ndarray
    """Complex axisymmetric phasor per interval, Pa."""
    a_plus_abs_pa: np.ndarray
    """ACW amplitude per interval: ``sqrt(max(|a+|^2 - v, 0))`` with ``v`` the mean square that the
    white noise (estimated from the fit residuals) adds to ``|a+|^2``; so a wave that is absent does
    not read as a spurious few pascals."""
    a_minus_abs_pa: np.ndarray
    """CW amplitude per interval, noise bias removed likewise."""
    spin_ratio_series: np.ndarray
    nodal_angle_series_deg: np.ndarray
    """Nodal line per interval, deg in [0, 180), NaN where undefined."""
    sensor_check: SensorCheck = field(repr=False)

    def quaternion(self) -> Quaternion:
        """The quaternion description of every interval."""
        return quaternion_state(self.a_plus, self.a_minus, self.a_plus_abs_pa, self.a_minus_abs_pa)

    def to_dict(self) -> dict[str, object]:
        """Record-level results as plain numbers (JSON-ready)."""
        return {
            "freq_hz": self.freq_hz,
            "a_plus_pa": self.a_plus_pa,
            "a_minus_pa": self.a_minus_pa,
            "a0_pa": self.a0_pa,
            "spin_ratio": self.spin_ratio,
            "amplitude_pa": self.amplitude_pa,
            "nodal_angle_deg": None if np.isnan(self.nodal_angle_deg) else self.nodal_angle_deg,
            "nodal_drift_rad_s": None if np.isnan(self.nodal_drift_rad_s) else self.nodal_drift_rad_s,
            "condition_number": self.condition_number,
            "intervals": int(self.time_s.size),
            "flagged_sensors": list(self.sensor_check.flagged),
        }


# -- layout ---------------------------------------------------------------------------------------
def spatial_matrix(sensor_angles_deg: np.ndarray) -> np.ndarray:
    """``[1, e^{i theta_k}, e^{-i theta_k}]`` (sensors, 3): maps (a0, a+, a-) to sensor phasors."""
    theta = np.deg2rad(np.asarray(sensor_angles_deg, dtype=float))
    return np.stack([np.ones_like(theta), np.exp(1j * theta), np.exp(-1j * theta)], axis=1).astype(complex)


def layout_condition(sensor_angles_deg: np.ndarray) -> float:
    """Condition number of the spatial fit for these azimuths (inf when singular)."""
    s = np.linalg.svd(spatial_matrix(sensor_angles_deg), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 1e-12 * s[0] else float("inf")


def layout_aliases(sensor_angles_deg: np.ndarray, orders: tuple[int, ...] = (2, -2)) -> dict[int, int]:
    """Orders m whose pattern ``e^{i m theta_k}`` the layout reads as one of the fitted orders 0, +1, -1."""
    matrix = spatial_matrix(sensor_angles_deg)
    theta = np.deg2rad(np.asarray(sensor_angles_deg, dtype=float))
    aliases = {}
    for m in orders:
        column = np.exp(1j * m * theta)
        coef, *_ = np.linalg.lstsq(matrix, column, rcond=None)
        if np.linalg.norm(matrix @ coef - column) < 1e-9 * np.linalg.norm(column):
            aliases[m] = (0, 1, -1)[int(np.argmax(np.abs(coef)))]
    return aliases


def check_layout(sensor_angles_deg: np.ndarray, max_condition: float = DEFAULT_MAX_CONDITION) -> float:
    """Refuse a layout that cannot separate the waves; returns its condition number."""
    angles = np.asarray(sensor_angles_deg, dtype=float)
    if angles.ndim != 1 or angles.size < 3:
        raise ModeLayoutError(
            f"sensor_angles_deg = {angles.tolist()}: need at least 3 sensors to separate A+ and A-"
        )
    if not np.all(np.isfinite(angles)):
        raise ModeLayoutError(f"sensor_angles_deg = {angles.tolist()}: angles must be finite")
    cond = layout_condition(angles)
    if not cond <= max_condition:
        raise ModeLayoutError(
            f"sensor_angles_deg = {angles.tolist()}: condition number {cond:.3g} exceeds {max_condition:g}; "
            "the layout cannot separate the ACW and CW waves (use at least 3 distinct azimuths, well spread)"
        )
    return cond


# -- frequency ------------------------------------------------------------------------------------
def estimate_frequency(pressure_pa: np.ndarray, sample_rate_hz: float) -> float:
    """Peak of the summed Hann-windowed power spectra, refined by log-parabolic interpolation, Hz."""
    p = np.asarray(pressure_pa, dtype=float)
    n = p.shape[0]
    spectrum = np.abs(np.fft.rfft((p - p.mean(axis=0)) * np.hanning(n)[:, None], axis=0)) ** 2
    power = spectrum.sum(axis=1)
    power[:3] = 0.0  # DC and the lowest bins are never the mode
    k = int(np.argmax(power))
    if k <= 0 or k >= power.size - 1 or power[k] <= 0:
        raise ModeAnalysisError("no spectral peak found in the pressure records (are the sensors silent?)")
    lm, l0, lp = np.log(np.maximum(power[k - 1 : k + 2], power[k] * 1e-300))
    denom = lm - 2.0 * l0 + lp
    delta = 0.5 * (lm - lp) / denom if denom < 0 else 0.0
    return float((k + delta) * sample_rate_hz / n)


# -- per-interval fit -----------------------------------------------------------------------------
@dataclass(frozen=True)
class _Fit:
    time_s: np.ndarray  # (n,)
    phasors: np.ndarray  # (n, sensors) complex: per-sensor Re{c e^{-i w t}} coefficients
    coefs: np.ndarray  # (n, 3) complex: a0, a+, a-
    noise_var: np.ndarray  # (n, 3): variance (|.|^2) that white noise adds to each of a0, a+, a-


def _interval_fit(
    p: np.ndarray, angles_deg: np.ndarray, sample_rate_hz: float, freq_hz: float, length: int
) -> _Fit:
    """Fit every interval of ``length`` samples (tail dropped)."""
    n_int = p.shape[0] // length
    segments = p[: n_int * length].reshape(n_int, length, p.shape[1])  # (n, L, K)
    t = np.arange(n_int * length).reshape(n_int, length) / sample_rate_hz
    w = 2.0 * np.pi * freq_hz
    basis = np.stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)], axis=2)  # (n, L, 3)
    gram = np.einsum("nla,nlb->nab", basis, basis)  # (n, 3, 3)
    rhs = np.einsum("nla,nlk->nak", basis, segments)  # (n, 3, K)
    beta = np.linalg.solve(gram, rhs)  # (n, 3, K): d_k, Re c_k, Im c_k
    phasors = beta[:, 1, :] + 1j * beta[:, 2, :]
    # Metric of (Re c, Im c) after profiling out each sensor's DC: Schur complement of the Gram.
    schur = gram[:, 1:, 1:] - np.einsum("na,nb->nab", gram[:, 1:, 0], gram[:, 0, 1:]) / gram[:, :1, :1]
    # Realified spatial matrix: (Re c_k, Im c_k) = R_k @ (Re a0, Im a0, Re a+, Im a+, Re a-, Im a-).
    e = spatial_matrix(angles_deg)  # (K, 3)
    real = np.zeros((e.shape[0], 2, 6))
    real[:, 0, 0::2], real[:, 0, 1::2] = e.real, -e.imag
    real[:, 1, 0::2], real[:, 1, 1::2] = e.imag, e.real
    obs = np.stack([phasors.real, phasors.imag], axis=2)  # (n, K, 2)
    normal = np.einsum("kia,nij,kjb->nab", real, schur, real)
    right = np.einsum("kia,nij,nkj->na", real, schur, obs)
    x = np.linalg.solve(normal, right[:, :, None])[:, :, 0]
    coefs = x[:, 0::2] + 1j * x[:, 1::2]
    # White-noise variance per sample from the per-sensor residuals; covariance of x is sigma^2 N^-1.
    rss = np.einsum("nlk,nlk->n", segments, segments) - np.einsum("nak,nak->n", beta, rhs)
    sigma2 = np.maximum(rss, 0.0) / max(p.shape[1] * (length - 3), 1)
    diag = np.diagonal(np.linalg.inv(normal), axis1=1, axis2=2)
    noise_var = sigma2[:, None] * (diag[:, 0::2] + diag[:, 1::2])
    return _Fit(t.mean(axis=1), phasors, coefs, noise_var)


def _debiased(phasor: np.ndarray, noise_var: np.ndarray) -> np.ndarray:
    """Amplitudes with the noise's mean-square contribution removed: ``sqrt(max(|a|^2 - var, 0))``."""
    return np.sqrt(np.maximum(np.abs(phasor) ** 2 - noise_var, 0.0))


def _phase_slope(time_s: np.ndarray, phasor: np.ndarray) -> float:
    """Slope of the unwrapped phase of a phasor series, rad/s."""
    return float(np.polyfit(time_s, np.unwrap(np.angle(phasor)), 1)[0])


def _carrier_correction_rad_s(fit: _Fit) -> float:
    """Angular-frequency error of the fit's carrier, from the drift of both waves' phases.

    With ``e^{-i omega t}``, a carrier ``delta`` too low makes both phasors turn at ``-delta``; a
    drifting nodal line turns them in opposite senses, so the carrier error is minus their mean rate.
    """
    amp_p, amp_m = np.abs(fit.coefs[:, 1]).mean(), np.abs(fit.coefs[:, 2]).mean()
    if min(amp_p, amp_m) >= NODAL_THRESHOLD * max(amp_p, amp_m):
        return -0.5 * (_phase_slope(fit.time_s, fit.coefs[:, 1]) + _phase_slope(fit.time_s, fit.coefs[:, 2]))
    dominant = 1 if amp_p >= amp_m else 2
    return -_phase_slope(fit.time_s, fit.coefs[:, dominant])


# -- derived quantities ---------------------------------------------------------------------------
def spin_ratio(a_plus_pa: np.ndarray | float, a_minus_pa: np.ndarray | float) -> np.ndarray:
    """``(A+ - A-) / (A+ + A-)`` (NaN where both are zero)."""
    ap, am = np.abs(a_plus_pa), np.abs(a_minus_pa)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (ap - am) / (ap + am)


def nodal_angle_deg(a_plus: np.ndarray, a_minus: np.ndarray) -> np.ndarray:
    """Nodal line of each (a+, a-) pair in [0, 180) deg; NaN when the smaller wave is < 5 %."""
    a_plus, a_minus = np.asarray(a_plus), np.asarray(a_minus)
    angle = np.mod(np.rad2deg(np.angle(a_minus * np.conj(a_plus))) / 2.0 + 90.0, 180.0)
    small, large = np.minimum(np.abs(a_plus), np.abs(a_minus)), np.maximum(np.abs(a_plus), np.abs(a_minus))
    return np.where(small >= NODAL_THRESHOLD * large, angle, np.nan)


def axial_mean_deg(angles_deg: np.ndarray) -> float:
    """Circular mean of axial angles (modulo 180 deg) in [0, 180); NaN for no or NaN-only input."""
    angles = np.asarray(angles_deg, dtype=float)
    angles = angles[np.isfinite(angles)]
    if angles.size == 0:
        return float("nan")
    resultant = np.exp(2j * np.deg2rad(angles)).mean()
    return float(np.mod(np.rad2deg(np.angle(resultant)) / 2.0, 180.0))


def quaternion_state(
    a_plus: np.ndarray,
    a_minus: np.ndarray,
    a_plus_abs_pa: np.ndarray | None = None,
    a_minus_abs_pa: np.ndarray | None = None,
) -> Quaternion:
    """Quaternion description (Ghirardo & Bothien 2018) of (a+, a-) phasor pairs.

    The amplitudes default to the phasors' magnitudes; pass noise-corrected ones to use those.
    """
    a_plus, a_minus = np.asarray(a_plus), np.asarray(a_minus)
    ap = np.abs(a_plus) if a_plus_abs_pa is None else np.asarray(a_plus_abs_pa)
    am = np.abs(a_minus) if a_minus_abs_pa is None else np.asarray(a_minus_abs_pa)
    alpha, beta = np.angle(a_plus), np.angle(a_minus)
    return Quaternion(
        amplitude_pa=np.sqrt(2.0 * (ap**2 + am**2)),
        nature_angle_rad=np.arctan(spin_ratio(ap, am)),
        orientation_deg=np.mod(np.rad2deg(beta - alpha) / 2.0, 180.0),
        temporal_phase_rad=np.angle(np.exp(-0.5j * (alpha + beta))),
    )


# -- sensor check ---------------------------------------------------------------------------------
def check_sensors(
    phasors: np.ndarray,
    sensor_angles_deg: np.ndarray,
    gain_tolerance: float = 0.1,
    phase_tolerance_deg: float = 10.0,
) -> SensorCheck:
    """Fit a complex gain per sensor to per-interval sensor phasors (intervals, sensors).

    Model ``c_kn = g_k [a+_n e^{i theta_k} + a-_n e^{-i theta_k}]``. With ``h = 1/g`` the corrected
    phasors ``h * c_n`` must lie in the span of the two wave patterns for every interval, a linear
    homogeneous condition ``P (h * c_n) = 0`` (P the projector off that span): ``h`` is the singular
    vector of the stacked conditions with the smallest singular value. It is unique (the gains are
    identifiable) only when the next singular value is clearly larger, i.e. when the mode's shape
    changes over the record. The gains are referred to the median sensor (median log-amplitude and
    median phase), so one bad sensor among good ones stands out instead of spreading over all.
    """
    c = np.asarray(phasors)  # (n, K)
    k = c.shape[1]
    e2 = spatial_matrix(sensor_angles_deg)[:, 1:]  # (K, 2)
    q, _ = np.linalg.qr(e2, mode="complete")
    off_span = q[:, 2:].conj().T  # (K - 2, K): rows orthogonal to both wave patterns
    stacked = (off_span[None, :, :] * c[:, None, :]).reshape(-1, k)
    _, sv, vh = np.linalg.svd(stacked, full_matrices=False)
    h = np.conj(vh[-1])
    ones = np.ones(k)
    unique = (
        sv.size >= 2 and sv[-2] > 5.0 * sv[-1] + 1e-9 * sv[0] and np.min(np.abs(h)) > 1e-6 * np.max(np.abs(h))
    )
    if not unique:
        detail = "mode shape does not change over the record: sensor gains are not identifiable"
        return SensorCheck(False, ones, np.zeros(k), (), detail)
    g = 1.0 / h
    g = g / (
        np.exp(np.median(np.log(np.abs(g)))) * np.exp(1j * (np.median(np.angle(g / g[0])) + np.angle(g[0])))
    )
    gain = np.abs(g)
    lead = -np.rad2deg(np.angle(g))
    waves = np.linalg.lstsq(g[:, None] * e2, c.T, rcond=None)[0]
    ap, am = np.abs(waves[0]).mean(), np.abs(waves[1]).mean()
    if min(ap, am) < NODAL_THRESHOLD * max(ap, am):
        detail = "the mode is a pure spin: sensor gains are not identifiable"
        return SensorCheck(False, gain, lead, (), detail)
    bad = (np.abs(gain - 1.0) > gain_tolerance) | (np.abs(lead) > phase_tolerance_deg)
    flagged = tuple(int(i) for i in np.flatnonzero(bad))
    detail = ", ".join(f"sensor {i}: gain {gain[i]:.3f}, phase lead {lead[i]:+.1f} deg" for i in flagged)
    return SensorCheck(True, gain, lead, flagged, detail)


# -- the analysis ---------------------------------------------------------------------------------
def analyse_mode(
    pressure_pa: np.ndarray,
    sensor_angles_deg: np.ndarray | list[float],
    sample_rate_hz: float,
    freq_hz: float | None = None,
    interval_s: float | None = None,
    *,
    max_condition: float = DEFAULT_MAX_CONDITION,
) -> ModeAnalysis:
    """Fit the two counter-rotating waves to pressure records.

    Parameters
    ----------
    pressure_pa:
        (samples, sensors) pressures in Pa, sampled uniformly from t = 0.
    sensor_angles_deg:
        Azimuth of each column, deg ACW from above (any layout of >= 3 distinct, spread azimuths).
    sample_rate_hz:
        Sampling rate.
    freq_hz:
        Mode frequency; estimated from the records when None (spectral peak, then refined so that the
        two waves' phases do not drift on average).
    interval_s:
        Length of each least-squares interval; default 10 periods of the mode.
    max_condition:
        Largest accepted condition number of the spatial fit.
    """
    p = np.asarray(pressure_pa, dtype=float)
    angles = np.asarray(sensor_angles_deg, dtype=float)
    if p.ndim != 2:
        raise ModeAnalysisError(f"pressure_pa has shape {p.shape}: expected (samples, sensors)")
    if p.shape[1] != angles.size:
        raise ModeAnalysisError(
            f"pressure_pa has {p.shape[1]} sensor columns but sensor_angles_deg has {angles.size} angles"
        )
    if not sample_rate_hz > 0:
        raise ModeAnalysisError(f"sample_rate_hz = {sample_rate_hz!r}: must be > 0")
    if not np.all(np.isfinite(p)):
        raise ModeAnalysisError("pressure_pa contains NaN or infinite samples")
    cond = check_layout(angles, max_condition)
    estimated = freq_hz is None
    freq = estimate_frequency(p, sample_rate_hz) if estimated else float(freq_hz)
    if not 0 < freq < sample_rate_hz / 2:
        raise ModeAnalysisError(f"freq_hz = {freq!r}: must be in (0, {sample_rate_hz / 2:g}) (Nyquist)")
    span_s = interval_s if interval_s is not None else DEFAULT_PERIODS_PER_INTERVAL / freq
    length = int(round(span_s * sample_rate_hz))
    if length < 4 or span_s * freq < 0.5:
        raise ModeAnalysisError(f"interval_s = {span_s!r}: must cover at least half a period and 4 samples")
    if p.shape[0] < length:
        raise ModeAnalysisError(
            f"record of {p.shape[0]} samples is shorter than one interval of {length} samples ({span_s:g} s)"
        )
    fit = _interval_fit(p, angles, sample_rate_hz, freq, length)
    if estimated and fit.time_s.size >= 3:
        for _ in range(2):
            freq += _carrier_correction_rad_s(fit) / (2.0 * np.pi)
            fit = _interval_fit(p, angles, sample_rate_hz, freq, length)
    a0, a_plus, a_minus = fit.coefs[:, 0], fit.coefs[:, 1], fit.coefs[:, 2]
    amp0, amp_plus, amp_minus = (_debiased(fit.coefs[:, i], fit.noise_var[:, i]) for i in range(3))
    mean_plus, mean_minus = float(amp_plus.mean()), float(amp_minus.mean())
    nodal_series = nodal_angle_deg(a_plus, a_minus)
    defined = min(mean_plus, mean_minus) >= NODAL_THRESHOLD * max(mean_plus, mean_minus)
    nodal_mean, drift = float("nan"), float("nan")
    if defined:
        nodal_mean = axial_mean_deg(nodal_series)
        if fit.time_s.size >= 2:
            drift = 0.5 * _phase_slope(fit.time_s, a_minus * np.conj(a_plus))
    return ModeAnalysis(
        freq_hz=float(freq),
        sample_rate_hz=float(sample_rate_hz),
        sensor_angles_deg=angles,
        interval_s=length / sample_rate_hz,
        condition_number=cond,
        aliases=layout_aliases(angles),
        a_plus_pa=mean_plus,
        a_minus_pa=mean_minus,
        a0_pa=float(amp0.mean()),
        spin_ratio=float(np.nanmean(spin_ratio(amp_plus, amp_minus))),
        amplitude_pa=float(np.hypot(mean_plus, mean_minus)),
        nodal_angle_deg=nodal_mean,
        nodal_drift_rad_s=drift,
        time_s=fit.time_s,
        a_plus=a_plus,
        a_minus=a_minus,
        a0=a0,
        a_plus_abs_pa=amp_plus,
        a_minus_abs_pa=amp_minus,
        spin_ratio_series=spin_ratio(amp_plus, amp_minus),
        nodal_angle_series_deg=nodal_series,
        sensor_check=check_sensors(fit.phasors, angles),
    )
