"""The defects of an intensified high-speed camera, added to defect-free images with a known truth.

The model (counts of a 12-bit camera behind a gated image intensifier), pixel ``p``:

    raw_p = clip(round(dark_p + R_p(G_p * (S_p + glow_p)) + read noise), 0, 2^bits - 1)

- ``S`` the defect-free image (counts a linear pixel of median gain would record);
- ``glow`` the background (glow of the hot metal, stray light), light that passes the intensifier like
  the flame's, so it is amplified and compressed with it;
- ``G`` the gain map: the intensifier's vignetting (a radial fall-off) times a pixel-to-pixel response
  non-uniformity, normalised so that its median is 1 (the defect-free image is in median-pixel counts);
- ``R_p(y) = y / (1 + y / saturation_p)``: a per-pixel soft saturation of the phosphor/MCP (a
  compression of 7-17 % at 4000 counts), deliberately not the polynomial the
  calibration fits;
- ``dark`` the dark offset: a mean level, a column fixed pattern and a per-pixel fixed pattern;
- hot pixels stuck at a high level (flickering frame to frame), dead pixels that answer nothing but
  their dark level.

:class:`CameraDefects` draws every map from one seed and makes the matching calibration stacks: dark
frames (no light), background frames (the glow, no flame) and flat-field frames (uniform light at
several levels). This module does not import the correction code (``reconstruction.preprocess``), so the
chain is tested against this truth, not against itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numba
import numpy as np


@numba.njit(cache=True, parallel=True)
def _raw_counts(light, glow, gain, inverse_saturation, dark, read, noisy, hot_index, hot_level, flicker, limit,
                out):  # pragma: no cover - compiled  # fmt: skip
    """out[k] = clip(rint(dark + R(gain (light[k] + glow)) + read[k]), 0, limit); hot pixels := their level
    + flicker: the model of the module docstring, one pass per frame."""
    rows, cols = light.shape[1], light.shape[2]
    for k in numba.prange(light.shape[0]):
        for r in range(rows):
            for c in range(cols):
                y = gain[r, c] * (light[k, r, c] + glow[r, c])
                value = dark[r, c] + y / (1.0 + y * inverse_saturation[r, c])
                if noisy:
                    value += read[k, r, c]
                value = np.rint(value)
                out[k, r, c] = 0 if value < 0 else (limit if value > limit else np.uint16(value))
        flat = out[k].reshape(rows * cols)
        for j in range(hot_index.size):
            value = np.rint(hot_level[j] + flicker[k, j])
            flat[hot_index[j]] = 0 if value < 0 else (limit if value > limit else np.uint16(value))


@dataclass(frozen=True)
class DefectParameters:
    """Sizes of the defects (counts of a 12-bit camera unless stated)."""

    dark_level_counts: float = 60.0
    dark_column_pattern_counts: float = 4.0
    """RMS of the per-column fixed pattern."""
    dark_pixel_pattern_counts: float = 3.0
    """RMS of the per-pixel fixed pattern."""
    glow_peak_counts: float = 150.0
    """Peak of the background glow (a broad blob low in the image: the hot dump plane)."""
    vignetting_edge: float = 0.55
    """Gain at the image corners relative to the centre (radial ``1 - (1 - edge) r^2``)."""
    prnu_rms: float = 0.03
    """Pixel-to-pixel gain non-uniformity (relative RMS)."""
    saturation_counts: tuple[float, float] = (20000.0, 50000.0)
    """Range of the per-pixel soft-saturation constant (uniform draw); smaller = more compression."""
    hot_fraction: float = 5e-4
    dead_fraction: float = 5e-4
    hot_level_counts: tuple[float, float] = (1500.0, 4000.0)
    hot_flicker_counts: float = 200.0
    read_noise_counts: float = 2.0
    bit_depth: int = 12


@dataclass
class CameraDefects:
    """Every defect map of one simulated camera, drawn from ``seed`` (the known truth of the tests)."""

    shape: tuple[int, int]
    seed: int = 0
    params: DefectParameters = field(default_factory=DefectParameters)

    def __post_init__(self) -> None:
        rows, cols = self.shape
        p = self.params
        rng = np.random.default_rng(self.seed)
        self._rng = np.random.default_rng(self.seed + 1)  # temporal noise, independent of the maps
        v, u = np.mgrid[0:rows, 0:cols].astype(np.float64)
        r2 = ((u - (cols - 1) / 2) / (cols / 2)) ** 2 + ((v - (rows - 1) / 2) / (rows / 2)) ** 2
        vignetting = 1.0 - (1.0 - p.vignetting_edge) * r2 / 2.0  # r2 = 2 at the corners
        gain = vignetting * (1.0 + p.prnu_rms * rng.standard_normal(self.shape))
        self.gain = gain / np.median(gain)
        """(rows, cols) gain map, median 1."""
        self.dark = (
            p.dark_level_counts
            + p.dark_column_pattern_counts * rng.standard_normal(cols)[None, :]
            + p.dark_pixel_pattern_counts * rng.standard_normal(self.shape)
        )
        """(rows, cols) mean dark level, counts."""
        self.glow = p.glow_peak_counts * np.exp(
            -(((u - 0.4 * cols) / (0.35 * cols)) ** 2) - ((v - rows) / (0.3 * rows)) ** 2
        )
        """(rows, cols) background glow before the intensifier, in defect-free counts."""
        self.saturation = rng.uniform(*p.saturation_counts, size=self.shape)
        """(rows, cols) soft-saturation constant of ``R_p``, counts."""
        n = rows * cols
        order = rng.permutation(n)
        n_hot, n_dead = int(round(p.hot_fraction * n)), int(round(p.dead_fraction * n))
        self.hot = np.zeros(self.shape, bool)
        self.hot.flat[order[:n_hot]] = True
        self.dead = np.zeros(self.shape, bool)
        self.dead.flat[order[n_hot : n_hot + n_dead]] = True
        self.hot_level = np.where(self.hot, rng.uniform(*p.hot_level_counts, size=self.shape), 0.0)
        self._live_gain = np.where(self.dead, 0.0, self.gain)
        self._inverse_saturation = 1.0 / self.saturation
        self._hot_index = np.flatnonzero(self.hot)
        self._hot_level_flat = self.hot_level.ravel()[self._hot_index]

    @property
    def bad_pixels(self) -> np.ndarray:
        """(rows, cols) True for hot and dead pixels."""
        return self.hot | self.dead

    def response(self, light: np.ndarray) -> np.ndarray:
        """Noiseless counts above dark, ``R_p(G_p * light)``, for light in defect-free counts."""
        y = self.gain * np.asarray(light, dtype=np.float64)
        return y / (1.0 + y / self.saturation)

    def apply(self, images: np.ndarray, *, glow: bool = True, noise: bool = True) -> np.ndarray:
        """Raw uint16 frames of defect-free ``images`` ((rows, cols) or (n, rows, cols), counts)."""
        light = np.asarray(images)
        if light.shape[-2:] != self.shape:
            raise ValueError(f"images are {light.shape[-2:]}, the camera is {self.shape}")
        frames = np.ascontiguousarray(
            light.reshape(-1, *self.shape), dtype=np.float64
        )  # one compiled variant
        p = self.params
        read = (p.read_noise_counts * self._rng.standard_normal(frames.shape) if noise
                else np.zeros((1, 1, 1)))  # fmt: skip
        n_hot = int(self.hot.sum())
        flicker = (p.hot_flicker_counts * self._rng.standard_normal((len(frames), n_hot)) if noise
                   else np.zeros((len(frames), n_hot)))  # fmt: skip
        out = np.empty(frames.shape, np.uint16)
        _raw_counts(frames, self.glow if glow else np.zeros(self.shape), self._live_gain, self._inverse_saturation,
                    self.dark, read, noise, self._hot_index, self._hot_level_flat, flicker,
                    float(2**p.bit_depth - 1), out)  # fmt: skip
        return out.reshape(light.shape)

    def dark_stack(self, n_frames: int) -> np.ndarray:
        """(n, rows, cols) dark frames (no light, no glow)."""
        return self.apply(np.zeros((n_frames, *self.shape)), glow=False)

    def background_stack(self, n_frames: int) -> np.ndarray:
        """(n, rows, cols) background frames: the glow without a flame."""
        return self.apply(np.zeros((n_frames, *self.shape)))

    def flat_stacks(self, levels_counts: Sequence[float], n_frames: int) -> list[np.ndarray]:
        """One (n, rows, cols) stack per level of uniform light (defect-free counts), no glow."""
        return [self.apply(np.full((n_frames, *self.shape), level), glow=False) for level in levels_counts]
