"""The simulated annulus acoustics: forcing, hot chamber, nodal drift, sensors."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.modes import analyse_mode
from foundation.config import default_sim_rig
from foundation.errors import ConfigError
from sim.annulus import AnnulusAcoustics, NodalDrift

FS = 12800.0
F = 955.0


def model(seed=2018, **acoustics):
    rig = default_sim_rig()
    rig.sim.seed = seed
    for key, value in acoustics.items():
        setattr(rig.sim.acoustics, key, value)
    return AnnulusAcoustics.from_rig(rig)


def measure(m, duration_s=0.5, start_s=0.0):
    t = start_s + np.arange(int(duration_s * FS)) / FS
    return analyse_mode(m.pressures_pa(t), m.sensor_angles_deg, FS, freq_hz=F)


def drive_pair(m, pair, amplitude_vpp, phase_deg=0.0):
    """Drive a speaker pair (channels) in anti-phase."""
    a, b = pair
    m.set_drive(a, amplitude_vpp=amplitude_vpp, phase_deg=phase_deg, freq_hz=F, on=True)
    m.set_drive(b, amplitude_vpp=amplitude_vpp, phase_deg=phase_deg + 180.0, freq_hz=F, on=True)


def cold_spin_setting(m, vpp=0.7):
    """White-box: pair drives that cancel the CW wave exactly on the cold linear model."""
    h = m.speaker_responses(hot=False)
    psi = np.deg2rad(m.speaker_azimuths_deg)
    b_minus = [h[i] * np.exp(1j * psi[i]) - h[j] * np.exp(1j * psi[j]) for i, j in ((0, 2), (1, 3))]
    d1 = -b_minus[0] / b_minus[1] * vpp  # the model's drive phasor is V e^{-i phase}
    drive_pair(m, (1, 3), vpp, 0.0)
    drive_pair(m, (2, 4), abs(d1), -np.rad2deg(np.angle(d1)))


def test_one_pair_makes_a_standing_wave_with_its_antinode_at_the_speakers():
    m = model(
        speaker_gain_error_fraction=0.0,
        speaker_phase_error_deg=0.0,
        nodal_drift_rad_s=0.0,
        nodal_rate_std_rad_s=0.0,
        noise_pa=0.0,
    )
    drive_pair(m, (1, 3), 0.5)
    r = measure(m)
    assert r.spin_ratio == pytest.approx(0.0, abs=1e-6)
    # speakers S1/S3 at 45/225 deg: pressure anti-node there, nodal line at 135 deg
    assert r.nodal_angle_deg == pytest.approx(135.0, abs=0.1)
    expected = 2 * 150.0 * 2.0 * np.tanh(0.25)  # two speakers, each pa_per_vpp * S tanh(V/S), at resonance
    assert r.a_plus_pa == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("lag_deg, sign", [(90.0, +1), (-90.0, -1)])
def test_pairs_in_quadrature_spin(lag_deg, sign):
    m = model(speaker_gain_error_fraction=0.0, speaker_phase_error_deg=0.0, noise_pa=0.0)
    drive_pair(m, (1, 3), 0.5, 0.0)
    drive_pair(m, (2, 4), 0.5, -lag_deg)
    assert measure(m).spin_ratio == pytest.approx(sign, abs=1e-3)


def test_speaker_errors_are_seeded_and_within_bounds():
    a, b, c = model(seed=1), model(seed=1), model(seed=2)
    assert np.array_equal(a.speaker_gain_errors, b.speaker_gain_errors)
    assert not np.array_equal(a.speaker_gain_errors, c.speaker_gain_errors)
    for m in (model(seed=s) for s in range(20)):
        assert np.all(np.abs(m.speaker_gain_errors) <= 0.3)
        assert np.all(np.abs(m.speaker_phase_errors_deg) <= 30.0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 2018])
def test_hot_chamber_turns_a_cold_spin_into_a_mixed_mode(seed):
    m = model(seed=seed)
    cold_spin_setting(m)
    assert measure(m).spin_ratio > 0.97
    m.hot = True
    hot = measure(m, start_s=10.0)
    assert 0.22 <= hot.spin_ratio <= 0.38  # the thesis measured 0.26 after tuning to 1 cold (5.4.1)


def test_nodal_line_drifts_at_about_30_rad_s():
    m = model()
    drive_pair(m, (1, 3), 0.6)
    m.hot = True
    rates = [measure(m, 1.0, start_s=s).nodal_drift_rad_s for s in (0.0, 5.0, 10.0)]
    assert np.all(np.abs(np.array(rates) - 30.0) < 5.0)
    assert np.mean(rates) == pytest.approx(30.0, abs=3.0)


def test_drift_path_is_consistent_once_generated():
    drift = NodalDrift(30.0, 1.5, 0.5, np.random.default_rng(1))
    t = np.linspace(-2.0, 3.0, 501)
    first = drift.angle_rad(t)
    assert np.allclose(drift.angle_rad(t[::-1]), first[::-1])
    assert np.allclose(drift.angle_rad(t[100:140]), first[100:140])
    drift.angle_rad(np.array([-20.0, 40.0]))  # extending both ways keeps what exists
    assert np.allclose(drift.angle_rad(t), first)
    assert np.allclose(np.diff(first) / np.diff(t), 30.0, atol=8.0)
    # the path is the seed's and the time's alone: another instance asked in another order agrees
    again = NodalDrift(30.0, 1.5, 0.5, np.random.default_rng(1))
    assert np.allclose(
        again.angle_rad(np.array([2.5, 0.7])), drift.angle_rad(np.array([2.5, 0.7])), atol=1e-9
    )
    assert np.allclose(again.angle_rad(t), first, atol=1e-9)


def test_drive_changes_and_outputs_off():
    m = model(noise_pa=0.0)
    drive_pair(m, (1, 3), 0.5)
    loud = measure(m).amplitude_pa
    drive_pair(m, (1, 3), 0.25)
    assert measure(m).amplitude_pa == pytest.approx(loud * np.tanh(0.125) / np.tanh(0.25), rel=1e-3)
    for channel in (1, 3):
        m.set_drive(channel, amplitude_vpp=0.25, phase_deg=0.0, freq_hz=F, on=False)
    assert np.all(m.pressures_pa(np.arange(100) / FS) == 0.0)


def test_resonance_and_off_resonance_response():
    m = model()
    assert abs(m.resonance(955.0, hot=False)) == pytest.approx(1.0)
    assert abs(m.resonance(900.0, hot=False)) < 0.75
    assert abs(m.resonance(800.0, hot=False)) < 0.35
    assert abs(m.resonance(955.0, hot=True)) == pytest.approx(0.912, abs=0.01)


def test_volts_through_the_kulite_chain_and_a_miscalibrated_sensor():
    m = model(noise_pa=0.0, miscalibrated_sensor="P2", miscalibration_gain=1.4, miscalibration_phase_deg=20.0)
    drive_pair(m, (1, 3), 0.5)
    drive_pair(m, (2, 4), 0.3, -60.0)
    t = np.arange(int(0.5 * FS)) / FS
    p = m.pressures_pa(t)
    v = m.volts(t)
    scale = 1000.0 * 4.2857e-3 * 1e-3  # amplifier gain * sensitivity (V/Pa)
    assert np.allclose(v[:, 0], p[:, 0] * scale)
    assert np.allclose(v[:, 2], p[:, 2] * scale)
    # P2 reads 1.4 times too much and lags 20 deg
    ref = np.exp(-2j * np.pi * F * t)
    c_true, c_meas = p[:, 1] @ ref.conj(), (v[:, 1] / scale) @ ref.conj()  # = N/2 * phasor
    assert abs(c_meas) / abs(c_true) == pytest.approx(1.4, rel=1e-3)
    # with e^{-i w t} a lag of 20 deg turns the phasor by +20 deg
    assert np.rad2deg(np.angle(c_meas / c_true)) == pytest.approx(20.0, abs=0.2)


def test_configuration_errors_name_the_field():
    rig = default_sim_rig()
    rig.sim.acoustics.hot_speaker_gain_factors = [1.0, 0.8]
    with pytest.raises(ConfigError, match="hot_speaker_gain_factors"):
        AnnulusAcoustics.from_rig(rig)
    rig = default_sim_rig()
    rig.sim.acoustics.miscalibrated_sensor = "P9"
    with pytest.raises(ConfigError, match="miscalibrated_sensor = 'P9'"):
        AnnulusAcoustics.from_rig(rig)


def test_miscalibrated_sensor_found_and_corrected_through_the_chain():
    from foundation.clock import ManualClock
    from sim.forcing_adapters import SimForcingRig

    rig = default_sim_rig()
    rig.sim.acoustics.miscalibrated_sensor = "P3"
    sim = SimForcingRig.from_rig(rig, ManualClock(), sample_rate_hz=FS)
    sim.acoustics.hot = True
    drive_pair(sim.acoustics, (1, 3), 0.6)
    drive_pair(sim.acoustics, (2, 4), 0.4, -40.0)
    p, rate = sim.recorder.record(1.0)
    check = analyse_mode(p, sim.recorder.sensor_angles_deg, rate, freq_hz=F).sensor_check
    assert check.flagged == (2,)
    assert check.gain[2] == pytest.approx(1.4, rel=0.03)
    assert check.phase_lead_deg[2] == pytest.approx(-20.0, abs=1.5)
    # the suggested corrections go into the rig config; the recorder applies them
    sensor = rig.sensors[2]
    sensor.gain_correction = float(check.gain_correction[2])
    sensor.phase_correction_deg = float(check.phase_correction_deg[2])
    p, rate = sim.recorder.record(1.0)
    assert analyse_mode(p, sim.recorder.sensor_angles_deg, rate, freq_hz=F).sensor_check.flagged == ()


def test_feeds_from_generator_outputs_and_serves_daq_channels():
    from types import SimpleNamespace

    m = model(noise_pa=0.0)
    out = {c: SimpleNamespace(amplitude_vpp=0.5, phase_deg=180.0 * (c > 2), freq_hz=F, output_on=c in (1, 3))
           for c in (1, 2, 3, 4)}  # fmt: skip
    m.set_drives(out)
    assert m.drive(1).on and not m.drive(2).on and m.drive(3).phase_deg == 180.0
    t = np.arange(64) / FS
    by_channel = m.volts_by_channel(t)
    assert set(by_channel) == {"ai0", "ai1", "ai2"}
    assert np.allclose(np.stack([by_channel[c] for c in ("ai0", "ai1", "ai2")], axis=1), m.volts(t))
