"""The Kulite chain: volts to pascals per sensor, with gain and phase corrections."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from foundation.config.pressure import Sensor
from foundation.errors import ConfigError
from foundation.kulite import pressure_from_volts, volts_from_pressure
from instruments.kulite import KuliteChain, sensor_pressure_pa

RATE_HZ = 51200.0
FREQ_HZ = 955.0


def test_thesis_sensitivity():
    """4.2857e-3 mV/Pa through a gain of 1000: 400 Pa is 1.714 V."""
    volts = volts_from_pressure(
        np.array([400.0]), zero_v=0.0, amplifier_gain=1000.0, sensitivity_mv_per_pa=4.2857e-3
    )
    assert volts[0] == pytest.approx(1.71428)


@settings(max_examples=50, deadline=None)
@given(
    p=st.floats(-5e4, 5e4),
    zero=st.floats(-0.5, 0.5),
    gain=st.floats(1.0, 1e4),
    sens=st.floats(1e-4, 1e-1),
)
def test_formula_round_trip(p, zero, gain, sens):
    kw = {"zero_v": zero, "amplifier_gain": gain, "sensitivity_mv_per_pa": sens}
    assert pressure_from_volts(volts_from_pressure(p, **kw), **kw) == pytest.approx(
        p, abs=1e-6 * (1 + abs(p))
    )


def _tone(phase_deg: float, amplitude: float = 1.0, n: int = 5120) -> np.ndarray:
    t = np.arange(n) / RATE_HZ
    return amplitude * np.cos(2 * np.pi * FREQ_HZ * t + np.deg2rad(phase_deg))


def _phase_deg(signal: np.ndarray) -> float:
    t = np.arange(signal.size) / RATE_HZ
    return float(np.rad2deg(np.angle(np.sum(signal * np.exp(-2j * np.pi * FREQ_HZ * t)))))


def test_gain_and_phase_correction_fix_a_miscalibrated_sensor():
    """A sensor reading 20 % low and 30 degrees late is corrected to the true pressure."""
    true_pa = 400.0 * _tone(10.0, n=51200)
    sensor = Sensor(
        name="P2",
        channel="ai1",
        azimuth_deg=120.0,
        zero_v=0.01,
        gain_correction=1.25,
        phase_correction_deg=30.0,
    )
    bad_pa = 0.8 * 400.0 * _tone(10.0 - 30.0, n=51200)
    volts = volts_from_pressure(bad_pa, zero_v=0.01, amplifier_gain=1000.0, sensitivity_mv_per_pa=4.2857e-3)
    fixed = sensor_pressure_pa(sensor, volts)
    middle = slice(5120, -5120)  # away from the FFT's record ends
    np.testing.assert_allclose(fixed[middle], true_pa[middle], atol=2.0)  # 0.5 % of 400 Pa
    assert _phase_deg(fixed) == pytest.approx(10.0, abs=0.2)


def test_chain_orders_sensors_and_skips_the_exposure_channel():
    sensors = [Sensor(name=f"P{i + 1}", channel=f"ai{i}", azimuth_deg=120.0 * i) for i in range(3)]
    chain = KuliteChain(sensors)
    assert chain.channels == ("ai0", "ai1", "ai2")
    np.testing.assert_array_equal(chain.azimuths_deg, [0.0, 120.0, 240.0])
    kw = {"zero_v": 0.0, "amplifier_gain": 1000.0, "sensitivity_mv_per_pa": 4.2857e-3}
    pressures = np.array([[100.0] * 4, [200.0] * 4, [300.0] * 4])
    volts = np.vstack(
        [np.full(4, 3.3), volts_from_pressure(pressures[[2, 0, 1]], **kw)]
    )  # ai3, ai2, ai0, ai1
    result = chain.pressures_pa(volts, ["ai3", "ai2", "ai0", "ai1"])
    assert result.shape == (4, 3)
    np.testing.assert_allclose(result, pressures.T)
    with pytest.raises(ConfigError, match=r"\['ai2'\]"):
        chain.pressures_pa(volts[:3], ["ai3", "ai0", "ai1"])
