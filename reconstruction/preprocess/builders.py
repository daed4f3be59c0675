"""Correction inputs from the sequencer's dark, background and flat runs (``/camera/frames``, streamed).

- dark: the mean of a ``dark`` run (no light; same gate and rate as the flame runs);
- background: the mean of a ``background`` run (rig hot, no flame), raw counts;
- flats: ``flat`` runs, one per light level or one stepping through levels (per-frame dataset
  ``/camera/flat_level``); each level's mean minus the dark is fitted by
  :func:`~reconstruction.preprocess.response.fit_response`, leaving out pixels whose flat mean reaches
  97 % of the camera's full scale (``/camera/frames`` attribute ``bit_depth``). A single-level run's
  level is its ``/camera`` attribute ``flat_level`` (relative light, e.g. from a calibrated source) if
  present, else ``intensifier_gate_width_s`` (the light integrated by the gate grows linearly with its
  width, the usual way to step an intensified camera through its range); or the caller gives ``levels``.

Every input records its run path, kind, frame count and checksum in ``sources``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from foundation.errors import RunFileError
from foundation.layout import CampaignLayout
from foundation.run_reader import RunFrames, RunReader
from reconstruction.averaging import BinMeans, stream_bin_means
from reconstruction.errors import ReconstructionInputError
from reconstruction.preprocess.chain import CorrectionInputs
from reconstruction.preprocess.config import PreprocessConfig
from reconstruction.preprocess.response import IntensifierResponse, fit_response

LEVEL_ATTRS = (("flat_level", "relative"), ("intensifier_gate_width_s", "s"))
FULL_SCALE_FRACTION = 0.97
"""A flat pixel whose mean reaches this fraction of the camera's full scale is left out of its fit."""


def _frames(run: RunReader, kind: str) -> RunFrames:
    if run.kind != kind:
        raise ReconstructionInputError(f"{run.path} is a {run.kind!r} run; a {kind!r} run is needed here")
    try:
        return run.frames()
    except RunFileError as exc:
        raise ReconstructionInputError(str(exc)) from None


def _source(path: str | Path, kind: str, means: BinMeans, frames: RunFrames) -> dict:
    return {
        "path": str(path),
        "kind": kind,
        "frames": means.frames_read,
        "checksum": means.checksum,
        "bit_depth": frames.bit_depth,
    }


def run_mean(path: str | Path, kind: str, chunk_frames: int = 256) -> tuple[np.ndarray, dict]:
    """Mean frame of the run at ``path`` (refused unless complete and of ``kind``) and its provenance."""
    with RunReader(path) as run:
        frames = _frames(run, kind)
        means = stream_bin_means(frames.data, chunk_frames=chunk_frames)
        return means.mean, _source(path, kind, means, frames)


def flat_level_means(path: str | Path, chunk_frames: int = 256) -> tuple[np.ndarray, list, str, dict]:
    """Mean image per light level of one ``flat`` run: ``(means (L, rows, cols), levels, units, source)``.

    A run stepping through several levels has a per-frame dataset ``/camera/flat_level`` (attribute
    ``units``); its frames are averaged per level in one streamed pass. A single-level run carries its
    level as a ``/camera`` attribute (:data:`LEVEL_ATTRS`); without one its level is ``None``.
    """
    with RunReader(path) as run:
        frames = _frames(run, "flat")
        if run.has("camera/flat_level"):
            level = run.dataset("camera/flat_level")
            per_frame = level[()]
            if per_frame.shape != (frames.count,):
                raise ReconstructionInputError(
                    f"{path}: /camera/flat_level has {per_frame.shape[0]} entries for {frames.count} frames"
                )
            levels, index = np.unique(per_frame, return_inverse=True)
            means = stream_bin_means(frames.data, index, len(levels), chunk_frames)
            units = str(level.attrs.get("units", "relative"))
            return means.bin_means, [float(v) for v in levels], units, _source(path, "flat", means, frames)
        means = stream_bin_means(frames.data, chunk_frames=chunk_frames)
        source = _source(path, "flat", means, frames)
        for attr, units in LEVEL_ATTRS:
            if attr in frames.settings:
                return means.mean[None], [float(frames.settings[attr])], units, source
        return means.mean[None], [None], "relative", source


def flat_response(
    paths: Sequence[str | Path],
    dark: np.ndarray,
    *,
    levels: Sequence[float] | None = None,
    degree: int = 3,
    chunk_frames: int = 256,
) -> tuple[IntensifierResponse, list[dict]]:
    """Fit the intensifier response to ``flat`` runs (one per level, or runs stepping through levels).

    ``levels`` (one per level found, in run order) overrides the levels the runs record.
    """
    means, found, units, sources, valid = [], [], set(), [], []
    for path in paths:
        run_means, run_levels, run_units, source = flat_level_means(path, chunk_frames)
        means.extend(run_means - dark)
        valid.extend(run_means < FULL_SCALE_FRACTION * (2 ** source["bit_depth"] - 1))
        found.extend(run_levels)
        units.add(run_units)
        sources.append(source | {"levels": run_levels})
    level_units = "relative"
    if levels is None:
        if None in found:
            names = " or ".join(a for a, _ in LEVEL_ATTRS)
            raise ReconstructionInputError(
                f"flat runs do not all record their light level (/camera/flat_level or /camera attribute "
                f"{names}): give the levels (levels=...)"
            )
        if len(units) > 1:
            raise ReconstructionInputError(
                f"flat runs record their levels in different units: {sorted(units)}"
            )
        levels, level_units = found, units.pop()
    if len(levels) != len(means):
        raise ReconstructionInputError(f"{len(levels)} levels given for {len(means)} flat levels in the runs")
    response = fit_response(
        np.stack(means),
        np.asarray(levels, float),
        degree=degree,
        level_units=level_units,
        valid=np.stack(valid),
    )
    return response, sources


def build_inputs(
    config: PreprocessConfig,
    *,
    dark_run: str | Path | None = None,
    background_run: str | Path | None = None,
    flat_runs: Sequence[str | Path] = (),
    flat_levels: Sequence[float] | None = None,
    chunk_frames: int = 256,
) -> CorrectionInputs:
    """The inputs the enabled steps of ``config`` need, from the runs given (a missing one stays None).

    The response is fitted when a step that uses it is on or auto; flat runs without a dark run are an
    error when such a step is on, and are not used when those steps are only auto.
    """
    sources: dict = {}
    dark = background = response = None
    if dark_run is not None:
        dark, sources["dark"] = run_mean(dark_run, "dark", chunk_frames)
    if background_run is not None:
        background, sources["background"] = run_mean(background_run, "background", chunk_frames)
    users = [s for s in ("linearity", "flat", "hot_pixels") if getattr(config, s) is not False]
    if flat_runs and users and dark is None:
        required = [s for s in users if getattr(config, s) is True]
        if required:
            raise ReconstructionInputError(
                f"flat runs need a dark run (the response is fitted above dark): measure one or set "
                f"{', '.join(f'{s} = false' for s in required)}"
            )
        flat_runs = ()
    if flat_runs and users:
        response, sources["flat"] = flat_response(
            flat_runs, dark, levels=flat_levels, degree=config.linearity_degree, chunk_frames=chunk_frames
        )
    return CorrectionInputs(dark=dark, background=background, response=response, sources=sources)


def view_inputs(
    campaign_root: str | Path, view_angle_deg: float, config: PreprocessConfig, chunk_frames: int = 256
) -> CorrectionInputs:
    """Inputs from a campaign's ``dark.h5``, ``background.h5`` and ``flat.h5`` of one view (complete ones).

    The flat fields are a property of camera and intensifier: without a ``flat.h5`` of its own, a view
    uses the campaign's (``CAMPAIGN/flat.h5``, recorded once). A run that is missing or not complete is
    not used; the chain then refuses a step that is on and needs it (an auto step stays off).
    """
    layout = CampaignLayout(Path(campaign_root))

    def complete(kind: str, angle: float | None = view_angle_deg) -> Path | None:
        return layout.run_path(angle, kind) if layout.run_state(angle, kind) == "complete" else None

    flat = complete("flat") or complete("flat", None)
    return build_inputs(
        config,
        dark_run=complete("dark"),
        background_run=complete("background"),
        flat_runs=[flat] if flat is not None else [],
        chunk_frames=chunk_frames,
    )
