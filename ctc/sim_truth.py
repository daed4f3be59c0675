"""Q of a processed campaign's volumes against the simulator's truth, for a campaign recorded on the
simulated rig (``ctc sim truth-q``).

The application layer joins what the layers below keep apart: the run files (foundation), the
simulator's truth regenerated from them (:mod:`sim.recorded_truth`) and the results of ``ctc process``
with the reconstruction's quality measure (reconstruction never imports sim). For every view the
results used, each frame of its forced run gets its true coefficients; the truth of the mean volume is
the field of the frames ``ctc process`` binned (those whose phase is well defined), the truth of a phase
bin the field of the frames it put in that bin (``/views/phases/view_*/bin_index`` of the results), pooled over the views as the
reconstruction pools their images.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from foundation.config.loader import load_rig_text
from foundation.layout import CampaignLayout, view_dir_name
from foundation.runfile import open_run
from reconstruction.grid import Grid
from reconstruction.pipeline.config import ProcessConfig
from reconstruction.quality import quality
from sim.annulus import ChannelDrive
from sim.flame_camera import PlateState
from sim.recorded_truth import TruthUnavailableError, check_truth_rig, frame_coefficients, truth_volumes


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
        raise TruthUnavailableError(f"{results_path}: no results file; run `ctc process {campaign_dir}` first")
    layout = CampaignLayout(campaign_dir)
    with h5py.File(results_path, "r") as f:
        check_plate_placement(str(f.attrs["config_toml"]), results_path)
        g = f["grid"].attrs
        grid = Grid(tuple(g["x_mm"]), tuple(g["y_mm"]), tuple(g["z_mm"]), voxels_per_mm=float(g["voxels_per_mm"]))
        mean = f["volumes/mean"][...]
        bins = f["volumes/bins"][...]
        labels = [str(label) for label in f["volumes/bins"].attrs["labels"]]
        reconstructed = np.asarray(f["volumes/bins"].attrs["reconstructed"], dtype=bool)
        angles = [float(a) for a in f["views/angle_deg"][...]]
        bin_index = {a: f[f"views/phases/{view_dir_name(a)}/bin_index"][...] for a in angles}
    views = [forced_run_truth(layout.run_path(a, "forced"), a) for a in angles]
    for view in views:
        if view.coefficients.shape[0] != bin_index[view.angle_deg].shape[0]:
            raise TruthUnavailableError(
                f"view {view.angle_deg:+.1f} deg: {view.coefficients.shape[0]} frames in the forced run, "
                f"{bin_index[view.angle_deg].shape[0]} in the results: process the campaign again"
            )
    freq_hz = max(v.freq_hz for v in views)
    binned = np.concatenate([v.coefficients[bin_index[v.angle_deg] >= 0] for v in views])  # the mean's frames
    used = [k for k in range(len(labels)) if reconstructed[k]]
    in_bin = [np.concatenate([v.coefficients[bin_index[v.angle_deg] == k] for v in views]) for k in used]
    truths = truth_volumes(grid, freq_hz, [binned, *in_bin])
    q_bins = {labels[k]: round(quality(bins[k], truth), 4) for k, truth in zip(used, truths[1:], strict=True)}
    return {
        "campaign": str(campaign_dir),
        "results": str(results_path),
        "views_deg": angles,
        "frames": int(binned.shape[0]),
        "forcing_freq_hz": freq_hz,
        "q_mean": round(quality(mean, truths[0]), 4),
        "q_bins": q_bins,
        "q_bins_min": min(q_bins.values(), default=None),
    }
