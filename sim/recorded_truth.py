"""The simulator's truth flame for a run it recorded, regenerated from what the run file holds.

A forced run recorded on the simulated rig with ``sim.frame_source = "flame"`` carries everything the
simulated flame camera used (``docs/run-file.md``): the rig file (seed, acoustics, flame settings), the
forcing each channel sent, and each frame's exposure time on the simulator's clock (the DAQ's
``simulated_trigger_time_s`` plus ``/camera/frame_time_s``). The acoustics are rebuilt from the seed (the
nodal drift is a function of the seed and the time alone: :class:`sim.annulus.NodalDrift`), driven as
recorded with the flame burning, and give each frame's coefficients exactly as
:meth:`sim.flame_camera.FlameFrames.coefficients` gave them when the frames were served. No state of the
simulator process is needed, and nothing is unpickled.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from foundation.config import RigConfig
from foundation.errors import CtcError
from sim.annulus import AnnulusAcoustics, ChannelDrive
from sim.flame_camera import FlameFrames, flame_acoustics


class TruthUnavailableError(CtcError):
    """The run cannot give the simulator's truth (not simulated, not the flame renderer, a field missing)."""


def check_truth_rig(rig: RigConfig, run: str) -> None:
    """Refuse a run whose frames have no 3D truth, naming what is missing."""
    if rig.sim is None:
        raise TruthUnavailableError(
            f"{run}: recorded on a real rig (its rig file has no [sim] table): no truth"
        )
    if rig.sim.frame_source != "flame":
        raise TruthUnavailableError(
            f"{run}: recorded with sim.frame_source = {rig.sim.frame_source!r}, a 2D stand-in with no 3D flame; "
            "record with sim.frame_source = 'flame' for a truth"
        )


def frame_coefficients(
    rig: RigConfig, drives: Mapping[int, ChannelDrive], times_s: np.ndarray
) -> tuple[np.ndarray, float]:
    """The flame's coefficients ``(n, 4)`` at the frames' simulator times and the forcing frequency (0:
    unforced), for the burning flame driven by ``drives`` (by generator channel; others off)."""
    acoustics = AnnulusAcoustics.from_rig(rig)
    for channel, drive in drives.items():
        acoustics.set_drive(channel, drive.amplitude_vpp, drive.phase_deg, drive.freq_hz, drive.on)
    acoustics.hot = True  # the frames were recorded with the flame lit
    frames = FlameFrames(rig, flame_acoustics(rig, acoustics), lambda: True, lambda: 0.0)
    return frames.coefficients(np.asarray(times_s, dtype=np.float64))
