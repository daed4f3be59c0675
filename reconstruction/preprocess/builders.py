"""Correction inputs from the sequencer's dark, background and flat runs (``/camera/frames``, streamed).

- dark: the mean of a ``dark`` run (no light; same gate and rate as the flame runs);
- background: the mean of a ``background`` run (rig hot, no flame), raw counts;
- flats: one ``flat`` run per light level; each run's mean minus the dark is fitted by
  :func:`~reconstruction.preprocess.response.fit_response`, leaving out pixels whose flat mean reaches
  97 % of the camera's full scale (``/camera/frames`` attribute ``bit_depth``). A run's level is its ``/camera`` attribute
  ``flat_level`` (relative light, e.g. from a calibrated source) if present, else
  ``intensifier_gate_width_s`` (the light integrated by the gate grows linearly with its width, the
  usual way to step an intensified camera through its range); or the caller gives ``levels``.

Every input records its run path, kind, frame count and checksum in ``sources``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ctc.runfile import open_run
from reconstruction.averaging import stream_bin_means
from reconstruction.errors import ReconstructionInputError
from reconstruction.preprocess.chain import CorrectionInputs
from reconstruction.preprocess.config import PreprocessConfig
from reconstruction.preprocess.response import IntensifierResponse, fit_response

LEVEL_ATTRS = (("flat_level", "relative"), ("intensifier_gate_width_s", "s"))
FULL_SCALE_FRACTION = 0.97
"""A flat pixel whose mean reaches this fraction of the camera's full scale is left out of its fit."""


def run_mean(path: str | Path, kind: str, chunk_frames: int = 256) -> tuple[np.ndarray, dict]:
    """Mean frame of the run at ``path`` (refused unless complete and of ``kind``) and its provenance."""
    with open_run(path) as f:
        actual = str(f.attrs.get("kind", ""))
        if actual != kind:
            raise ReconstructionInputError(f"{path} is a {actual!r} run; a {kind!r} run is needed here")
        if "frames" not in f["camera"]:
            raise ReconstructionInputError(f"{path} has no /camera/frames")
        frames = f["camera/frames"]
        if frames.shape[0] == 0:
            raise ReconstructionInputError(f"{path} holds no frames")
        means = stream_bin_means(frames, chunk_frames=chunk_frames)
        bit_depth = int(frames.attrs.get("bit_depth", 16))
        levels = {attr: float(f["camera"].attrs[attr]) for attr, _ in LEVEL_ATTRS if attr in f["camera"].attrs}
    source = {
        "path": str(path), "kind": kind, "frames": means.frames_read, "checksum": means.checksum,
        "bit_depth": bit_depth,
    }
    return means.mean, source | levels


def flat_response(
    paths: Sequence[str | Path],
    dark: np.ndarray,
    *,
    levels: Sequence[float] | None = None,
    degree: int = 3,
    chunk_frames: int = 256,
) -> tuple[IntensifierResponse, list[dict]]:
    """Fit the intensifier response to one ``flat`` run per light level."""
    means, sources, valid = [], [], []
    for path in paths:
        mean, source = run_mean(path, "flat", chunk_frames)
        means.append(mean - dark)
        valid.append(mean < FULL_SCALE_FRACTION * (2 ** source["bit_depth"] - 1))
        sources.append(source)
    units = "relative"
    if levels is None:
        levels, units = _levels_from_attrs(sources)
    if len(levels) != len(means):
        raise ReconstructionInputError(f"{len(levels)} levels given for {len(means)} flat runs")
    response = fit_response(
        np.stack(means), np.asarray(levels, float), degree=degree, level_units=units, valid=np.stack(valid)
    )
    return response, sources


def _levels_from_attrs(sources: list[dict]) -> tuple[list[float], str]:
    for attr, units in LEVEL_ATTRS:
        if all(attr in s for s in sources):
            return [s[attr] for s in sources], units
    names = " or ".join(a for a, _ in LEVEL_ATTRS)
    raise ReconstructionInputError(
        f"flat runs do not all carry /camera attribute {names}: give the light levels (levels=...)"
    )


def build_inputs(
    config: PreprocessConfig,
    *,
    dark_run: str | Path | None = None,
    background_run: str | Path | None = None,
    flat_runs: Sequence[str | Path] = (),
    flat_levels: Sequence[float] | None = None,
    chunk_frames: int = 256,
) -> CorrectionInputs:
    """The inputs the enabled steps of ``config`` need, from the runs given (a missing one stays None)."""
    sources: dict = {}
    dark = background = response = None
    if dark_run is not None:
        dark, sources["dark"] = run_mean(dark_run, "dark", chunk_frames)
    if background_run is not None:
        background, sources["background"] = run_mean(background_run, "background", chunk_frames)
    if flat_runs and (config.flat or config.linearity or config.hot_pixels):
        if dark is None:
            raise ReconstructionInputError("flat runs need a dark run (the response is fitted above dark)")
        response, sources["flat"] = flat_response(
            flat_runs, dark, levels=flat_levels, degree=config.linearity_degree, chunk_frames=chunk_frames
        )
    return CorrectionInputs(dark=dark, background=background, response=response, sources=sources)

