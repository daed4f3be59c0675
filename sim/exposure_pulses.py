"""The camera's exposure pulses as the DAQ's exposure channel records them.

Each exposure is a TTL pulse ``[start, start + gate]``. A sample of the DAQ is modelled as the mean of
the signal over one sample period centred on the sample instant (an ideal anti-alias average), then
the delta-sigma filter delays the data by ``filter_delay_samples``: sample ``k`` shows the signal at
time ``(k - filter_delay_samples) / sample_rate_hz``.
"""

from __future__ import annotations

import numpy as np


def exposure_voltage(
    starts_s: np.ndarray,
    gate_s: float,
    *,
    sample_rate_hz: float,
    n_samples: int,
    filter_delay_samples: float = 0.0,
    high_v: float = 5.0,
    low_v: float = 0.0,
) -> np.ndarray:
    """Voltage samples (n_samples,) of the exposure channel for pulses starting at ``starts_s``.

    Sample ``k`` is taken at DAQ time ``k / sample_rate_hz`` (t = 0 at the start trigger).
    """
    signal = np.zeros(n_samples)
    a = np.asarray(starts_s, dtype=np.float64) * sample_rate_hz + filter_delay_samples  # pulse edges, samples
    b = a + gate_s * sample_rate_hz
    first = np.floor(a - 0.5).astype(np.int64)
    width = int(np.ceil(gate_s * sample_rate_hz)) + 3
    for offset in range(width):
        k = first + offset
        overlap = np.clip(np.minimum(b, k + 0.5) - np.maximum(a, k - 0.5), 0.0, 1.0)
        inside = (k >= 0) & (k < n_samples) & (overlap > 0)
        np.add.at(signal, k[inside], overlap[inside])
    return low_v + (high_v - low_v) * np.clip(signal, 0.0, 1.0)
