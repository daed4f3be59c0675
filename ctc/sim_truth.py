"""Q of a processed campaign's volumes against the simulator's truth, for a campaign recorded on the
simulated rig (``ctc sim truth-q``).

The application layer joins what the layers below keep apart: the run files (foundation), the
simulator's truth regenerated from them (:mod:`sim.recorded_truth`) and the results of ``ctc process``
(reconstruction never imports sim). For every view the results used, each frame of its forced run
gets its true coefficients, and the demo's scorer (:func:`ctc.demo.scoring.score_against`) takes it
from there: the truth of a phase bin is the field of the frames ``ctc process`` put in that bin, pooled
over the views, that of the mean volume the field of every binned frame.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ctc.demo.scoring import score_against
from foundation.config.loader import load_rig_text
from foundation.layout import CampaignLayout
from foundation.runfile import open_run
from reconstruction.pipeline.config import ProcessConfig
from sim.annulus import ChannelDrive
from sim.flame import VFlame
from sim.flame_camera import PlateState
from sim.recorded_truth import TruthUnavailableError, check_truth_rig, frame_coefficients


@dataclass(frozen=True)
class ViewTruth:
    """One view's forced frames: their true coefficients and the forcing frequency."""

    angle_deg: float
    coefficients: np.ndarray
    freq_hz: float


def forced_run_truth(path: Path, angle_deg: float) -> ViewTruth:
    """The true coefficients of every frame of the forced run at ``path`` (from the file alone)."""
    with open_run(path) as f:
        rig = load_rig_text(str(f.attrs["rig_toml"]), f"{path} (rig_toml)")
        check_truth_rig(rig, str(path))
        trigger_s = f["daq"].attrs.get("simulated_trigger_time_s") if "daq" in f else None
        if trigger_s is None or "camera/frame_time_s" not in f:
            raise TruthUnavailableError(
                f"{path}: no frame times on the simulator's clock (/daq simulated_trigger_time_s and "
                "/camera/frame_time_s): recorded before they were kept; record the view again"
            )
        times_s = float(trigger_s) + f["camera/frame_time_s"][...]
        drives: dict[int, ChannelDrive] = {}
        forcing = f["forcing"] if "forcing" in f else None
        if forcing is not None and bool(forcing.attrs.get("enabled", False)):
            freq = float(forcing.attrs["freq_hz"])
            for channel, vpp, phase in zip(forcing["channel"][...], forcing["amplitude_vpp"][...],
                                           forcing["phase_deg"][...], strict=True):  # fmt: skip
                drives[int(channel)] = ChannelDrive(float(vpp), float(phase), freq, True)
    coefficients, freq_hz = frame_coefficients(rig, drives, times_s)
    return ViewTruth(angle_deg, coefficients, freq_hz)


def check_plate_placement(config_toml: str, results_path: Path) -> None:
    """The volumes are in the truth's frame only when the calibration placed the plate where the simulated
    rig puts it (``[calibration] placement_origin_mm``); else name the setting to process with."""
    placed = tuple(ProcessConfig.model_validate(tomllib.loads(config_toml)).calibration.placement_origin_mm)
    sim_plate = tuple(PlateState().placement.origin_mm)
    if not np.allclose(placed, sim_plate):
        raise TruthUnavailableError(
            f"{results_path}: calibrated with the plate at {list(placed)} mm, but the simulated rig's plate sits "
            f"at {list(sim_plate)} mm: the volumes are not in the truth's frame; process with [calibration] "
            f"placement_origin_mm = {list(sim_plate)}"
        )


def truth_q(campaign_dir: Path, results_path: Path) -> dict[str, object]:
    """Q of the mean volume and of every reconstructed phase volume of ``results_path`` against the
    simulator's truth of the campaign at ``campaign_dir`` (:class:`TruthUnavailableError` naming what is
    missing when the campaign cannot give it)."""
    if not results_path.is_file():
        raise TruthUnavailableError(
            f"{results_path}: no results file; run `ctc process {campaign_dir}` first"
        )
    layout = CampaignLayout(campaign_dir)
    with h5py.File(results_path, "r") as f:
        check_plate_placement(str(f.attrs["config_toml"]), results_path)
        labels = [str(label) for label in f["volumes/bins"].attrs["labels"]]
        angles = [float(a) for a in f["views/angle_deg"][...]]
    views = {a: forced_run_truth(layout.run_path(a, "forced"), a) for a in angles}

    def coefficients_of(angle_deg: float, frames: int) -> np.ndarray:
        coefficients = views[angle_deg].coefficients
        if coefficients.shape[0] != frames:
            raise TruthUnavailableError(
                f"view {angle_deg:+.1f} deg: {coefficients.shape[0]} frames in the forced run, {frames} in "
                f"the results: process the campaign again"
            )
        return coefficients

    scores = score_against(results_path, coefficients_of, VFlame(), max(v.freq_hz for v in views.values()))
    q_bins = {label: round(q, 4) for label, q in zip(labels, scores.q_bins, strict=True) if not math.isnan(q)}
    return {
        "campaign": str(campaign_dir),
        "results": str(results_path),
        "views_deg": angles,
        "frames": int(sum(scores.frames_per_bin)),
        "forcing_freq_hz": max(v.freq_hz for v in views.values()),
        "q_mean": round(scores.q_mean, 4),
        "q_bins": q_bins,
        "q_bins_min": min(q_bins.values(), default=None),
    }
