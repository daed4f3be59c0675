"""What the simulated camera's sensor records from the light that reaches it.

The frame sources (the rendered flame, the synthetic flame) produce the light in defect-free counts
with the intensifier's shot noise (:data:`light_noise`); this turns it into recorded counts:

- ``defects = False`` (the default rig): the frame sources' own model, :class:`IntensifierNoise` with
  its dark offset and read noise (nothing to do here but the dark and flat-field scenes);
- ``defects = True`` (``[sim] camera_defects``): :class:`sim.camera_defects.CameraDefects` per frame
  shape, drawn from the rig's seed: dark offset with fixed patterns, the background glow (stray light of
  the hot rig; whenever the lens sees the burner), the intensifier's gain map and per-pixel
  non-linearity, hot and dead pixels, read noise.

The scenes the sequencer's cold runs need: the capped lens (no light: :meth:`SimSensor.dark`) and the
flat-field source behind a diffuser (uniform light, no glow: :meth:`SimSensor.uniform`).
"""

from __future__ import annotations

import threading

import numpy as np

from sim.camera_defects import CameraDefects
from sim.frame_sources import IntensifierNoise

SHOT_NOISE_ONLY = IntensifierNoise(dark_counts=0.0, read_noise_counts=0.0)
"""The frame sources' noise when the defects add the dark level and read noise."""


class SimSensor:
    """Light frames -> recorded uint16 frames, with or without the camera defects."""

    def __init__(self, defects: bool, seed: int, noise: IntensifierNoise | None = None) -> None:
        self.defects = bool(defects)
        self.seed = int(seed)
        self.noise = noise or IntensifierNoise()
        """The whole noise model without defects (dark offset and read noise included)."""
        self._rng = np.random.default_rng(seed + 17)
        self._cameras: dict[tuple[int, int], CameraDefects] = {}
        self._lock = threading.Lock()

    @property
    def light_noise(self) -> IntensifierNoise:
        """The noise a frame source must add: shot noise only when the defects add the rest."""
        return SHOT_NOISE_ONLY if self.defects else self.noise

    def camera(self, shape: tuple[int, int]) -> CameraDefects:
        """The defect maps of frames of ``shape`` (one draw per shape, from the seed)."""
        key = (int(shape[0]), int(shape[1]))
        with self._lock:
            if key not in self._cameras:
                self._cameras[key] = CameraDefects(key, seed=self.seed)
            return self._cameras[key]

    def record(self, light: np.ndarray, *, glow: bool = True) -> np.ndarray:
        """Frames of ``light`` (n, rows, cols) from a source using :attr:`light_noise`."""
        if not self.defects:
            return np.asarray(light)
        camera = self.camera(np.shape(light)[-2:])
        with self._lock:
            return camera.apply(light, glow=glow)

    def dark(self, n: int, shape: tuple[int, int]) -> np.ndarray:
        """``n`` frames with the lens capped."""
        return self.uniform(n, shape, 0.0)

    def uniform(self, n: int, shape: tuple[int, int], level_counts: float) -> np.ndarray:
        """``n`` frames of uniform light (defect-free counts; no glow: a diffuser covers the lens)."""
        with self._lock:
            light = self.light_noise.apply(np.full((n, *shape), float(level_counts)), self._rng)
        return self.record(light, glow=False)
