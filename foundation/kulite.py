"""The Kulite bridge-amplifier chain as a pure formula, shared by the driver side and the simulator.

``v = zero_v + amplifier_gain * sensitivity_v_per_pa * p_pa`` and its inverse
``p_pa = (v - zero_v) / (amplifier_gain * sensitivity_v_per_pa)``; sensitivities are given in mV/Pa
(the thesis's sensor: 4.2857e-3 mV/Pa, so with a gain of 1000 one pascal is 4.2857 mV).
"""

from __future__ import annotations

import numpy as np


def volts_per_pa(sensitivity_mv_per_pa: float, amplifier_gain: float) -> float:
    """Volts at the DAQ per pascal at the sensor."""
    return amplifier_gain * sensitivity_mv_per_pa * 1e-3


def pressure_from_volts(
    volts: np.ndarray, *, zero_v: float, amplifier_gain: float, sensitivity_mv_per_pa: float
) -> np.ndarray:
    """Pascals from the amplifier's output volts."""
    return (np.asarray(volts, dtype=np.float64) - zero_v) / volts_per_pa(
        sensitivity_mv_per_pa, amplifier_gain
    )


def volts_from_pressure(
    pressure_pa: np.ndarray, *, zero_v: float, amplifier_gain: float, sensitivity_mv_per_pa: float
) -> np.ndarray:
    """The amplifier's output volts for a pressure (what the simulator feeds the DAQ)."""
    return zero_v + np.asarray(pressure_pa, dtype=np.float64) * volts_per_pa(
        sensitivity_mv_per_pa, amplifier_gain
    )
