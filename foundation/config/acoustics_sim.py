"""The ``sim.acoustics`` section: parameters of the simulated annulus acoustics (``sim/annulus.py``).

Defaults give the thesis's situation (5.4.1): speaker responses with errors up to +-30 % in gain and
+-30 deg in phase; a burning chamber that changes the responses of the speakers differently and the
ACW and CW gains differently, so that a setting tuned cold to SR = 1 gives about SR = 0.3 hot; a nodal
line that turns at about 30 rad/s; mode amplitudes of a few hundred pascals for about 1 Vpp.
See ``docs/forcing-tuning.md`` for the model.
"""

from __future__ import annotations

from pydantic import Field, NonNegativeFloat, PositiveFloat

from foundation.config.base import Section


class AcousticsSim(Section):
    """The simulated first azimuthal mode and its forcing by the speakers."""

    pa_per_vpp: PositiveFloat = Field(
        150.0, description="peak Pa of each wave per Vpp on one ideal speaker at resonance (cold)"
    )
    resonance_hz: PositiveFloat = Field(955.0, description="resonance of the first azimuthal mode, cold")
    hot_resonance_hz: PositiveFloat = Field(980.0, description="resonance with the flame burning")
    quality_factor: PositiveFloat = Field(10.0, description="Q of the resonance (response 1 at resonance)")
    saturation_vpp: PositiveFloat = Field(
        2.0, description="speaker compression: effective drive = S tanh(V / S) with S this value"
    )
    speaker_gain_error_fraction: float = Field(
        0.3, ge=0.0, lt=1.0, description="per-speaker gain errors are drawn uniformly in +-this fraction"
    )
    speaker_phase_error_deg: float = Field(
        30.0, ge=0.0, le=180.0, description="per-speaker phase errors are drawn uniformly in +-this"
    )
    hot_speaker_gain_factors: list[PositiveFloat] = Field(
        default_factory=lambda: [1.0, 0.75, 1.0, 0.75],
        description="per speaker, multiplies its gain when hot",
    )
    hot_speaker_phase_shift_deg: list[float] = Field(
        default_factory=lambda: [0.0, 50.0, 0.0, 50.0], description="per speaker, added to its phase when hot"
    )
    hot_speaker_error_fraction: float = Field(
        0.05, ge=0.0, lt=1.0, description="extra seeded per-speaker gain scatter when hot, +-fraction"
    )
    hot_speaker_phase_error_deg: float = Field(
        5.0, ge=0.0, le=180.0, description="extra seeded per-speaker phase scatter when hot, +-deg"
    )
    acw_gain: PositiveFloat = Field(1.0, description="gain of the ACW wave (A+), cold")
    cw_gain: PositiveFloat = Field(1.0, description="gain of the CW wave (A-), cold")
    hot_acw_gain: PositiveFloat = Field(1.0, description="gain of the ACW wave (A+), hot")
    hot_cw_gain: PositiveFloat = Field(1.1, description="gain of the CW wave (A-), hot")
    nodal_drift_rad_s: float = Field(
        30.0, description="mean angular rate of the nodal line (arg(A-/A+) turns twice as fast)"
    )
    nodal_rate_std_rad_s: NonNegativeFloat = Field(
        1.5, description="standard deviation of the nodal line's rate about its mean (random walk)"
    )
    nodal_rate_correlation_s: PositiveFloat = Field(0.5, description="correlation time of the rate's wander")
    noise_pa: NonNegativeFloat = Field(8.0, description="white pressure noise at each sensor, RMS Pa, cold")
    hot_noise_pa: NonNegativeFloat = Field(
        15.0, description="white pressure noise at each sensor, RMS Pa, hot"
    )
    miscalibrated_sensor: str | None = Field(
        None, description="name of a sensor whose real sensitivity and phase differ from its configuration"
    )
    miscalibration_gain: PositiveFloat = Field(
        1.4, description="real / configured sensitivity of that sensor"
    )
    miscalibration_phase_deg: float = Field(
        20.0, ge=-180.0, le=180.0, description="phase lag of that sensor's signal, deg"
    )
