"""Azimuthal mode analysis against known two-wave signals."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.modes import (
    ModeAnalysisError,
    ModeLayoutError,
    analyse_mode,
    layout_aliases,
    layout_condition,
)
from foundation.errors import CtcError

FS = 51200.0
F = 955.0


def two_waves(
    angles_deg,
    a_plus=300.0,
    a_minus=150.0,
    drift_rad_s=30.0,
    noise=0.05,
    duration_s=1.0,
    fs=FS,
    freq=F,
    gains=None,
    seed=0,
    wobble_rad=0.2,
):
    """p_k(t) = Re{(A+ e^{-i Phi} e^{i theta_k} + A- e^{i Phi} e^{-i theta_k}) e^{-i w t}} + white noise.

    ``Phi`` turns at ``drift_rad_s`` with a slow wobble (a drifting nodal line); ``noise`` is the RMS
    white noise as a fraction of sqrt(A+^2 + A-^2); ``gains`` multiply each sensor's phasor.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration_s * fs))) / fs
    theta = np.deg2rad(np.asarray(angles_deg, dtype=float))
    phi = drift_rad_s * t + wobble_rad * np.sin(3.0 * t)
    ap = a_plus * np.exp(0.4j) * np.exp(-1j * phi)
    am = a_minus * np.exp(1.3j) * np.exp(1j * phi)
    c = ap[:, None] * np.exp(1j * theta) + am[:, None] * np.exp(-1j * theta)
    if gains is not None:
        c = c * np.asarray(gains)
    p = np.real(c * np.exp(-2j * np.pi * freq * t)[:, None])
    return p + rng.normal(0.0, noise * np.hypot(a_plus, a_minus), p.shape)


LAYOUTS = [
    [0, 120, 240],
    [0, 90, 200],
    [0, 90, 180, 270],
    [10, 80, 170, 300],
    [0, 72, 144, 216, 288],
    [0, 50, 130, 220, 290],
    [0, 60, 120, 180, 240, 300],
    [5, 40, 100, 170, 250, 320],
]


@pytest.mark.parametrize("angles", LAYOUTS, ids=lambda a: "-".join(map(str, a)))
@pytest.mark.parametrize("a_plus, a_minus", [(300.0, 150.0), (400.0, 0.0), (100.0, 380.0), (250.0, 250.0)])
def test_waves_recovered_within_targets(angles, a_plus, a_minus):
    p = two_waves(angles, a_plus, a_minus)
    r = analyse_mode(p, angles, FS, freq_hz=F)
    amplitude = np.hypot(a_plus, a_minus)
    assert abs(r.a_plus_pa - a_plus) <= 0.02 * amplitude
    assert abs(r.a_minus_pa - a_minus) <= 0.02 * amplitude
    assert abs(r.spin_ratio - (a_plus - a_minus) / (a_plus + a_minus)) <= 0.01
    assert r.amplitude_pa == pytest.approx(amplitude, rel=0.02)


@pytest.mark.parametrize("angles", [LAYOUTS[0], LAYOUTS[3], LAYOUTS[7]], ids=["3eq", "4uneq", "6uneq"])
def test_frequency_estimated_when_not_given(angles):
    p = two_waves(angles, 300.0, 160.0, freq=961.3)
    r = analyse_mode(p, angles, FS)
    assert r.freq_hz == pytest.approx(961.3, abs=0.05)
    assert abs(r.spin_ratio - 140.0 / 460.0) <= 0.01
    assert abs(r.a_minus_pa - 160.0) <= 0.02 * np.hypot(300.0, 160.0)


@settings(max_examples=25, deadline=None)
@given(
    angles=st.lists(st.floats(0.0, 359.0), min_size=3, max_size=6),
    a_plus=st.floats(20.0, 500.0),
    a_minus=st.floats(0.0, 500.0),
    seed=st.integers(0, 1000),
)
def test_any_well_conditioned_layout(angles, a_plus, a_minus, seed):
    """Any layout with condition number <= 4 meets the targets (errors grow with the condition)."""
    cond = layout_condition(angles)
    if cond > 100.0:
        with pytest.raises(ModeLayoutError):
            analyse_mode(np.zeros((2000, len(angles))), angles, FS, freq_hz=F)
        return
    if cond > 4.0:
        return
    p = two_waves(angles, a_plus, a_minus, seed=seed, duration_s=0.5)
    r = analyse_mode(p, angles, FS, freq_hz=F)
    amplitude = np.hypot(a_plus, a_minus)
    assert abs(r.a_plus_pa - a_plus) <= 0.02 * amplitude
    assert abs(r.a_minus_pa - a_minus) <= 0.02 * amplitude
    assert abs(r.spin_ratio - (a_plus - a_minus) / (a_plus + a_minus)) <= 0.01


def test_nodal_line_of_a_fixed_standing_mode():
    # standing wave with pressure anti-node at 30 deg: p ~ cos(theta - 30) -> nodal line at 120 deg
    angles = [0, 120, 240]
    t = np.arange(int(FS * 0.5)) / FS
    theta = np.deg2rad(angles)
    p = 200.0 * np.cos(theta - np.deg2rad(30.0))[None, :] * np.cos(2 * np.pi * F * t)[:, None]
    r = analyse_mode(p, angles, FS, freq_hz=F)
    assert r.spin_ratio == pytest.approx(0.0, abs=1e-6)
    assert r.nodal_angle_deg == pytest.approx(120.0, abs=0.01)
    assert r.nodal_drift_rad_s == pytest.approx(0.0, abs=1e-6)
    assert np.allclose(r.nodal_angle_series_deg, 120.0, atol=0.01)


def test_acw_wave_is_a_plus():
    # a wave travelling towards +theta (anticlockwise): p = cos(theta - w t)
    angles = [0, 100, 230]
    t = np.arange(int(FS * 0.2)) / FS
    theta = np.deg2rad(angles)
    p = 100.0 * np.cos(theta[None, :] - 2 * np.pi * F * t[:, None])
    r = analyse_mode(p, angles, FS, freq_hz=F)
    assert r.a_plus_pa == pytest.approx(100.0, rel=1e-6)
    assert r.a_minus_pa == pytest.approx(0.0, abs=1e-6)
    assert r.spin_ratio == pytest.approx(1.0, abs=1e-9)
    assert np.isnan(r.nodal_angle_deg) and np.isnan(r.nodal_drift_rad_s)


def test_drift_rate_measured():
    angles = [0, 120, 240]
    p = two_waves(angles, 300.0, 150.0, drift_rad_s=-31.5)
    r = analyse_mode(p, angles, FS, freq_hz=F)
    # Phi = -31.5 t + 0.2 sin(3t): mean slope over 1 s from the least-squares line
    t = r.time_s
    expected = np.polyfit(t, -31.5 * t + 0.2 * np.sin(3.0 * t), 1)[0]
    assert r.nodal_drift_rad_s == pytest.approx(expected, abs=0.05)
    assert 0.0 <= r.nodal_angle_deg < 180.0


def test_axisymmetric_part_does_not_leak_into_the_waves():
    angles = [0, 70, 160, 250]
    t = np.arange(int(FS * 0.5)) / FS
    p = (
        two_waves(angles, 200.0, 100.0, noise=0.0, duration_s=0.5)
        + 80.0 * np.cos(2 * np.pi * F * t + 0.7)[:, None]
    )
    r = analyse_mode(p, angles, FS, freq_hz=F)
    assert r.a0_pa == pytest.approx(80.0, rel=0.01)
    assert r.a_plus_pa == pytest.approx(200.0, rel=0.01)
    assert r.a_minus_pa == pytest.approx(100.0, rel=0.01)


def test_quaternion_nature_angle_is_arctan_spin_ratio():
    angles = [0, 120, 240]
    r = analyse_mode(two_waves(angles, 300.0, 100.0, noise=0.0, duration_s=0.2), angles, FS, freq_hz=F)
    q = r.quaternion()
    assert np.allclose(np.tan(q.nature_angle_rad), r.spin_ratio_series)
    assert np.allclose(q.amplitude_pa, np.sqrt(2 * (r.a_plus_abs_pa**2 + r.a_minus_abs_pa**2)))
    # orientation is the anti-node: 90 deg from the nodal line
    assert np.allclose(np.mod(q.orientation_deg + 90.0, 180.0), r.nodal_angle_series_deg)


@pytest.mark.parametrize(
    "angles",
    [[0, 120], [0, 0, 120], [0, 180, 360], [10, 10.01, 10.02], [0, 120, float("nan")]],
    ids=["two", "duplicate", "same-mod-360", "clustered", "nan"],
)
def test_degenerate_layouts_refused(angles):
    p = np.zeros((1000, len(angles)))
    with pytest.raises(ModeLayoutError, match="sensor_angles_deg") as info:
        analyse_mode(p, angles, FS, freq_hz=F)
    assert isinstance(info.value, CtcError)


def test_three_equally_spaced_sensors_report_m2_aliasing():
    assert layout_condition([0, 120, 240]) == pytest.approx(1.0)
    assert layout_aliases([0, 120, 240]) == {2: -1, -2: 1}
    assert layout_aliases([0, 72, 144, 216, 288]) == {}


def test_bad_inputs_name_the_problem():
    with pytest.raises(ModeAnalysisError, match="3 sensor columns but sensor_angles_deg has 4"):
        analyse_mode(np.zeros((100, 3)), [0, 90, 180, 270], FS, freq_hz=F)
    with pytest.raises(ModeAnalysisError, match="shorter than one interval"):
        analyse_mode(np.zeros((10, 3)), [0, 120, 240], FS, freq_hz=F)
    with pytest.raises(ModeAnalysisError, match="Nyquist"):
        analyse_mode(np.zeros((1000, 3)), [0, 120, 240], 1000.0, freq_hz=600.0)


@pytest.mark.parametrize("angles", [[0, 120, 240], [0, 60, 180, 250]])
def test_sensor_check_flags_a_miscalibrated_sensor(angles):
    gains = np.ones(len(angles), dtype=complex)
    gains[1] = 1.4 * np.exp(1j * np.deg2rad(20.0))  # 40 % too sensitive, lagging 20 deg
    r = analyse_mode(two_waves(angles, 300.0, 150.0, gains=gains), angles, FS, freq_hz=F)
    check = r.sensor_check
    assert check.determined
    assert check.flagged == (1,)
    assert check.gain[1] == pytest.approx(1.4, rel=0.02)
    assert check.phase_lead_deg[1] == pytest.approx(-20.0, abs=1.0)
    assert check.phase_correction_deg[1] == pytest.approx(20.0, abs=1.0)
    assert np.allclose(np.delete(check.gain, 1), 1.0, atol=0.02)


def test_sensor_check_passes_good_sensors_and_knows_its_limits():
    angles = [0, 120, 240]
    assert analyse_mode(two_waves(angles), angles, FS, freq_hz=F).sensor_check.flagged == ()
    # a mode whose shape never changes cannot tell a gain error from the mode itself
    static = two_waves(angles, drift_rad_s=0.0, wobble_rad=0.0, gains=[1.0, 1.4, 1.0])
    fixed = analyse_mode(static, angles, FS, freq_hz=F).sensor_check
    assert not fixed.determined
    assert fixed.flagged == ()
    assert "not identifiable" in fixed.detail
