"""The simulated rig's default frame source: a synthetic V-flame image that follows the acoustic phase.

A stand-in for the full flame renderer (which images the 3D OH* field through the quartz enclosure):
cheap, any resolution, and coupled to the rest of the simulated rig, so a DAQ-triggered recording
shows a flame that breathes with the forcing:

- no flame lit: dark frames (intensifier dark offset and read noise only);
- lit, unforced (pressure amplitude at the flame below ``forced_threshold_pa``): the mean flame;
- lit and forced: the flame interpolated between ``n_phases`` images over the cycle of the pressure
  at the flame (the first burner's azimuth), its heat release modulated by ``modulation`` and the
  two branches of the V out of step (the spinning component hits the flame from one side).

The image: two Gaussian ridges rising from the bluff-body edges (13 mm body, so the ridges start at
+-6.5 mm) and opening at ``half_angle_deg``, fading with height, at a scale of ``px_per_mm`` about the
image centre (bottom at the dump plane). Counts through :class:`sim.frame_sources.IntensifierNoise`.

The SimRig holds the source as ``model.frame_source(times_s, shape) -> uint16 (n, rows, cols)``; the
simulated camera calls it with each frame's exposure centre. Replace that one attribute to plug in
another renderer. A recording is taken at exposure time (:meth:`SyntheticFlameFrames.capture`): with
``lit_at`` (the SimRig's record of when the flame burned) each frame shows the flame as it was when it
was exposed, lit or out, however late it is read out, as the real camera keeps its frames.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np

from sim.annulus import AnnulusAcoustics
from sim.frame_sources import IntensifierNoise, PhaseImageSource


class SyntheticFlameFrames:
    """``frames(times_s, shape)``: the synthetic flame at the acoustic phase of each time.

    ``flame_lit`` is a callable (the SimRig's flame state); ``lit_at(times_s) -> bool array`` (optional)
    whether it burned at given past times; ``acoustics`` gives the pressure at the flame.
    """

    def __init__(
        self,
        acoustics: AnnulusAcoustics,
        flame_lit: Callable[[], bool],
        *,
        lit_at: Callable[[np.ndarray], np.ndarray] | None = None,
        flame_azimuth_deg: float = 0.0,
        n_phases: int = 24,
        peak_counts: float = 2000.0,
        modulation: float = 0.3,
        forced_threshold_pa: float = 20.0,
        half_angle_deg: float = 30.0,
        px_per_mm: float = 5.0,
        noise: IntensifierNoise | None = None,
        seed: int = 0,
    ) -> None:
        self.acoustics = acoustics
        self.flame_lit = flame_lit
        self.lit_at = lit_at
        self.flame_azimuth_deg = float(flame_azimuth_deg)
        self.n_phases = int(n_phases)
        self.peak_counts = float(peak_counts)
        self.modulation = float(modulation)
        self.forced_threshold_pa = float(forced_threshold_pa)
        self.half_angle_deg = float(half_angle_deg)
        self.px_per_mm = float(px_per_mm)
        self.noise = noise or IntensifierNoise()
        self._seed = seed
        self._lock = threading.Lock()
        self._sources: dict[tuple[int, int], tuple[PhaseImageSource, PhaseImageSource, PhaseImageSource]] = {}

    # -- the acoustic phase at the flame --------------------------------------------------------
    def pressure_phasor(self, times_s: np.ndarray) -> tuple[np.ndarray, float]:
        """Complex pressure envelope ``c(t)`` at the flame (``p = Re{c e^{-i omega t}}``) of the strongest
        forcing frequency, and that frequency (0 and zeros when nothing forces)."""
        t = np.asarray(times_s, dtype=np.float64)
        waves = self.acoustics.waves()
        if not waves:
            return np.zeros(t.shape, dtype=complex), 0.0
        freq, a_plus, a_minus = max(waves, key=lambda w: abs(w[1]) + abs(w[2]))
        theta = np.deg2rad(self.flame_azimuth_deg)
        turn = np.exp(1j * self.acoustics.nodal_drift_angle_rad(t))
        return a_plus * np.exp(1j * theta) / turn + a_minus * np.exp(-1j * theta) * turn, float(freq)

    def phase_rad(self, times_s: np.ndarray) -> np.ndarray:
        """Phase of the pressure at the flame: ``p = |c| cos(phase)``."""
        t = np.asarray(times_s, dtype=np.float64)
        c, freq = self.pressure_phasor(t)
        return 2 * np.pi * freq * t - np.angle(c)

    # -- images ---------------------------------------------------------------------------------
    def mean_image(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Expected counts of the left and right branches of the mean flame, each (rows, cols)."""
        rows, cols = shape
        x_mm = (np.arange(cols) - (cols - 1) / 2) / self.px_per_mm
        h_mm = (rows - 1 - np.arange(rows))[:, None] / self.px_per_mm  # height above the bottom row
        slope = np.tan(np.deg2rad(self.half_angle_deg))
        width_mm = 1.0 + 0.05 * h_mm
        fade = np.exp(-h_mm / 30.0) * (1 - np.exp(-h_mm / 2.0))
        branches = []
        for side in (-1.0, 1.0):
            centre = side * (6.5 + slope * h_mm)
            branches.append(
                self.peak_counts * fade * np.exp(-0.5 * ((x_mm[None, :] - centre) / width_mm) ** 2)
            )
        return branches[0], branches[1]

    def _sources_for(self, shape: tuple[int, int]) -> tuple[PhaseImageSource, ...]:
        with self._lock:
            if shape not in self._sources:
                left, right = self.mean_image(shape)
                phases = 2 * np.pi * np.arange(self.n_phases) / self.n_phases
                m = self.modulation
                forced = np.stack(
                    [left * (1 + m * np.cos(p + 0.4)) + right * (1 + m * np.cos(p - 0.4)) for p in phases]
                )
                seed = self._seed + len(self._sources)
                self._sources[shape] = (
                    PhaseImageSource(forced, phase_of_time=self.phase_rad, noise=self.noise, seed=seed),
                    PhaseImageSource((left + right)[None], noise=self.noise, seed=seed + 1000),
                    PhaseImageSource(np.zeros((1, *shape)), noise=self.noise, seed=seed + 2000),
                )
            return self._sources[shape]

    def capture(self, times_s: np.ndarray, shape: tuple[int, int]) -> Callable[[int, int], np.ndarray]:
        """Expose frames at ``times_s`` (called at the trigger); returns ``render(first, count)`` for the
        readout. Forced or steady is decided now; lit or out per frame at its exposure time (``lit_at``;
        without it, the state at the trigger)."""
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        forced, steady, dark = self._sources_for((int(shape[0]), int(shape[1])))
        lit_now = self.flame_lit()
        c, _ = self.pressure_phasor(t[:1])
        flame = steady if c.size == 0 or abs(c[0]) < self.forced_threshold_pa else forced

        def render(first: int, count: int) -> np.ndarray:
            times = t[first : first + count]
            lit = self.lit_at(times) if self.lit_at is not None else np.full(times.shape, lit_now)
            frames = flame(times) if lit.any() else dark(times)
            if lit.any() and not lit.all():
                frames[~lit] = dark(times[~lit])
            return frames

        return render

    def __call__(self, times_s: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """Frames exposed at ``times_s`` and read out at once."""
        t = np.asarray(times_s, dtype=np.float64).reshape(-1)
        return self.capture(t, shape)(0, t.size)
