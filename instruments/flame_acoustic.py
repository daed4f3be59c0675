"""A flame detector for a rig without a flame sensor: the combustion noise in the Kulite pressures.

A burning flame adds broadband combustion noise to the chamber's pressure; a cold chamber carries only
the sensors' and amplifiers' noise. :func:`broadband_noise_pa` estimates the broadband noise of a record
robustly against tones (the forcing, the driven mode): the median of the Hann-windowed periodogram of
white noise of variance ``s^2`` is ``ln 2 * s^2 * sum(w^2)``, and the few bins a tone occupies (the
window's side lobes fall off fast) do not move a median.
:class:`AcousticFlameDetector` keeps the verdict of the latest record (``noise > noise_threshold_pa``)
and says nothing (``None``) once it is older than ``max_age_s``: it only sees while the DAQ records
(the hot runs and the hot tuning), and only as fast as one record arrives. See ``docs/safety.md``.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from foundation.clock import Clock


def broadband_noise_pa(pressure_pa: np.ndarray) -> float:
    """The broadband (white) noise RMS of a record ``(samples, sensors)``, Pa: the median over sensors."""
    p = np.asarray(pressure_pa, dtype=np.float64)
    if p.ndim == 1:
        p = p[:, None]
    n = p.shape[0]
    if n < 16:
        raise ValueError(f"a record of {n} samples is too short to judge the noise (16 at least)")
    window = np.hanning(n)[:, None]  # its side lobes fall fast: a strong tone stays in a few bins
    spectrum = np.abs(np.fft.rfft((p - p.mean(axis=0)) * window, axis=0)[2:-2]) ** 2
    return float(np.median(np.sqrt(np.median(spectrum, axis=0) / (math.log(2.0) * np.sum(window**2)))))


class AcousticFlameDetector:
    """The flame as the latest pressure record shows it (see the module docstring)."""

    def __init__(self, clock: Clock, noise_threshold_pa: float, max_age_s: float = 0.5) -> None:
        self.clock = clock
        self.noise_threshold_pa = float(noise_threshold_pa)
        self.max_age_s = float(max_age_s)
        self._lock = threading.Lock()
        self._verdict: tuple[float, bool, float] | None = None
        """``(clock time, lit, noise Pa)`` of the latest record."""

    def feed(self, pressure_pa: np.ndarray) -> bool:
        """Judge one pressure record (the newest the DAQ gave); returns whether it shows a flame."""
        noise = broadband_noise_pa(pressure_pa)
        lit = noise > self.noise_threshold_pa
        with self._lock:
            self._verdict = (self.clock.now(), lit, noise)
        return lit

    @property
    def last_noise_pa(self) -> float | None:
        verdict = self._verdict
        return None if verdict is None else verdict[2]

    def flame_lit(self) -> bool | None:
        with self._lock:
            verdict = self._verdict
        if verdict is None or self.clock.now() - verdict[0] > self.max_age_s:
            return None
        return verdict[1]

    def ignite(self) -> bool | None:
        """No igniter: the operator lights the flame."""
        return None
