"""Frame sources for the simulated camera: ``frames(times_s) -> uint16 (n, rows, cols)``.

:class:`PhaseImageSource` makes frames at any time from images precomputed at equally spaced phases
of the forcing cycle (e.g. 48 phases of the flame rendered through :class:`sim.optics.RefractedCamera`),
interpolating linearly in phase, so a 20000-frame recording costs one interpolation per frame, not a
projection. The phase of a time comes from the forcing frequency or from any callable (the simulated
acoustic field, with its drifting nodal line). :class:`IntensifierNoise` turns the expected signal into
counts as a gated intensifier + 12-bit camera would: photon (shot) noise amplified by the gain, dark
offset and read noise, quantised and clipped to the bit depth.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np


@dataclass(frozen=True)
class IntensifierNoise:
    """Counts from an expected signal (counts): ``gain * Poisson(signal / gain) + dark + read noise``."""

    counts_per_photoelectron: float = 4.0
    """Intensifier gain expressed as camera counts per detected photoelectron."""
    dark_counts: float = 40.0
    read_noise_counts: float = 3.0
    bit_depth: int = 12

    def apply(self, signal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        electrons = rng.poisson(np.maximum(signal, 0.0) / self.counts_per_photoelectron)
        counts = electrons * self.counts_per_photoelectron + self.dark_counts
        if self.read_noise_counts > 0:
            counts = counts + rng.normal(0.0, self.read_noise_counts, size=signal.shape)
        return np.clip(np.rint(counts), 0, 2**self.bit_depth - 1).astype(np.uint16)


@numba.njit(cache=True)
def _interpolate_counts(images, i0, i1, w, limit, out):  # pragma: no cover - compiled
    """out[k] = clip(rint((1 - w[k]) images[i0[k]] + w[k] images[i1[k]]), 0, limit), in one pass."""
    rows, cols = images.shape[1], images.shape[2]
    for k in range(out.shape[0]):
        a, b = images[i0[k]], images[i1[k]]
        wk = w[k]
        for r in range(rows):
            for c in range(cols):
                value = np.rint(a[r, c] + wk * (b[r, c] - a[r, c]))
                out[k, r, c] = 0 if value < 0 else (limit if value > limit else np.uint16(value))


class PhaseImageSource:
    """Frames interpolated between images at equally spaced phases.

    Parameters
    ----------
    phase_images:
        ``(n_phases, rows, cols)`` expected counts at phases ``2 pi k / n_phases``.
    freq_hz, phase0_rad:
        Phase of a time ``t`` is ``2 pi freq_hz t + phase0_rad`` unless ``phase_of_time`` is given.
    phase_of_time:
        ``times_s -> phases_rad``, e.g. from the simulated pressure at the flame.
    noise:
        Intensifier + quantisation model; ``None`` gives the noiseless expected counts, rounded.
    """

    def __init__(
        self,
        phase_images: np.ndarray,
        *,
        freq_hz: float = 0.0,
        phase0_rad: float = 0.0,
        phase_of_time: Callable[[np.ndarray], np.ndarray] | None = None,
        noise: IntensifierNoise | None = None,
        seed: int = 0,
    ) -> None:
        images = np.ascontiguousarray(phase_images, dtype=np.float32)
        if images.ndim != 3 or images.shape[0] < 1:
            raise ValueError(f"phase_images must be shaped (n_phases, rows, cols), got {images.shape}")
        self.images = images
        self.shape = images.shape[1:]
        self._freq_hz = freq_hz
        self._phase0 = phase0_rad
        self._phase_of_time = phase_of_time
        self.noise = noise
        self._rng = np.random.default_rng(seed)

    def phases_rad(self, times_s: np.ndarray) -> np.ndarray:
        t = np.asarray(times_s, dtype=np.float64)
        if self._phase_of_time is not None:
            return np.asarray(self._phase_of_time(t), dtype=np.float64)
        return 2 * np.pi * self._freq_hz * t + self._phase0

    def _weights(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n_phases = self.images.shape[0]
        position = np.mod(self.phases_rad(times_s), 2 * np.pi) / (2 * np.pi) * n_phases
        i0 = np.floor(position).astype(np.int64) % n_phases
        return i0, (i0 + 1) % n_phases, (position - np.floor(position)).astype(np.float32)

    def expected(self, times_s: np.ndarray) -> np.ndarray:
        """Noiseless expected counts (n, rows, cols) float32 at ``times_s``."""
        i0, i1, w = self._weights(times_s)
        out = self.images[i1]  # fancy indexing: a new array, safe to work in place
        out -= self.images[i0]
        out *= w[:, None, None]
        out += self.images[i0]
        return out

    def __call__(self, times_s: np.ndarray) -> np.ndarray:
        times_s = np.asarray(times_s, dtype=np.float64)
        out = np.empty((len(times_s), *self.shape), dtype=np.uint16)
        if self.noise is None:
            _interpolate_counts(self.images, *self._weights(times_s), 2**16 - 1, out)
            return out
        for start in range(0, len(times_s), 32):  # bounded temporaries for large frames
            expected = self.expected(times_s[start : start + 32])
            out[start : start + 32] = self.noise.apply(expected, self._rng)
        return out
