"""The validity gate applied to a run file being closed: the evidence read from it, the verdict written.

:func:`judge_open_run` reads what :mod:`acquisition.validity` judges from the open run file
(``/camera/signal_counts``, the frame check's counts, ``/daq/pressure_pa`` and ``/daq/pressure_v``; the
mean calibration image's dots) and writes the verdict into ``/validity`` attributes (``valid``,
``reasons``, ``flameless_frames``, ``flame_monitor``), so the file says what was checked whichever way
it is closed.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence

import h5py
import numpy as np

from acquisition.validity import ValidityLimits, Verdict, judge_calibration_run, judge_hot_run
from foundation.errors import CtcError, RunFileError
from foundation.run_reader import RunReader, mean_frame
from foundation.runfile import RunWriter

log = logging.getLogger(__name__)

SIGNAL_DATASET = "camera/signal_counts"
HOT_KINDS = ("unforced", "forced")
CALIBRATION_KINDS = ("calibration", "calibration_repeat")


def _peak_volts(f: h5py.File) -> float:
    if "daq/pressure_v" not in f or f["daq/pressure_v"].size == 0:
        return 0.0
    return float(np.max(np.abs(f["daq/pressure_v"][...])))


def judge_file(
    f: h5py.File,
    kind: str,
    range_v: float,
    flame_samples: Sequence[tuple[float, bool]] | None,
    background_signal_counts: float,
    limits: ValidityLimits,
) -> Verdict:
    """The verdict on the run of ``kind`` in the open file ``f`` (kinds without a rule: valid)."""
    if kind in CALIBRATION_KINDS:
        # OpenCV and SciPy load when a plate is judged, not for `ctc --help`
        from analysis.dots import detect_dots

        try:
            dots = len(detect_dots(mean_frame(f["camera/frames"]), view=kind))
        except CtcError as exc:
            log.warning("%s: dot detection failed: %s", kind, exc)
            dots = 0
        return judge_calibration_run(dots, limits)
    if kind not in HOT_KINDS:
        return Verdict()
    camera = f["camera"].attrs
    pressure = f["daq/pressure_pa"] if "daq/pressure_pa" in f else None
    return judge_hot_run(
        frame_signal_counts=f[SIGNAL_DATASET][...] if SIGNAL_DATASET in f else np.zeros(0),
        requested_frames=int(camera.get("requested_frames", 0)),
        frames_without_pulse=int(camera.get("frames_without_pulse", 0)),
        pressure_samples=None if pressure is None else int(pressure.shape[0]),
        expected_pressure_samples=int(f["daq"].attrs.get("requested_samples", -1)),
        pressure_peak_v=_peak_volts(f),
        range_v=range_v,
        flame_samples=flame_samples,
        background_signal_counts=background_signal_counts,
        limits=limits,
    )


def judge_open_run(
    writer: RunWriter,
    range_v: float,
    flame_samples: Sequence[tuple[float, bool]] | None,
    background_signal_counts: float,
    limits: ValidityLimits,
) -> Verdict:
    """Judge the open run and record the verdict in ``/validity``; the caller closes the run."""
    with writer.locked() as f:
        verdict = judge_file(f, writer.kind, range_v, flame_samples, background_signal_counts, limits)
    group = "validity"
    with writer.locked() as f:
        if group not in f:
            f.create_group(group)
    writer.set_attrs(
        group,
        valid=verdict.valid,
        reasons=json.dumps(list(verdict.reasons)),
        flameless_frames=-1 if verdict.flameless_frames is None else verdict.flameless_frames,
        flame_monitor="none (decided from the images)"
        if flame_samples is None
        else f"{len(flame_samples)} samples",
    )
    for reason in verdict.reasons:
        writer.log_event(f"validity: {reason}", level="error")
    return verdict


def background_signal(paths: Sequence) -> float:
    """The largest mean frame signal of the complete dark / background runs at ``paths`` (0 without)."""
    levels = [0.0]
    for path in paths:
        try:
            with RunReader(path) as run:
                if run.has(SIGNAL_DATASET) and run.dataset(SIGNAL_DATASET).size:
                    levels.append(float(np.mean(run.dataset(SIGNAL_DATASET)[...])))
        except RunFileError as exc:
            log.warning("no background level: %s", exc)
    return max(levels)
