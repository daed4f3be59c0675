"""``ctc sim truth-q``: runs recorded on the simulated rig (the flame renderer) give the simulator's truth
regenerated from the run files alone; a small campaign processed by ``ctc process`` is scored against it."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest
from sequencer_support import SAVED_FORCING, fast_rig, sim_bench
from test_acquisition_faults import saved_setting

from acquisition.forcing_setting import save_setting
from acquisition.plan import load_plan
from ctc.cli.main import main
from ctc.sim_truth import check_plate_placement, forced_run_truth
from foundation.config import RigConfig
from foundation.config.loader import validate
from foundation.layout import CampaignLayout
from foundation.runfile import open_run
from reconstruction.pipeline.config import ProcessConfig
from sim.recorded_truth import TruthUnavailableError

PLAN = """
name = "truth"
views = [{views}]
{camera}
[calibration]
images = 2
[forced]
frames = {frames}
frame_rate_hz = 10000
"""


def record(folder, views_deg, runs, camera="", frames=40):
    """Record ``runs`` of every view on the flame-rendering simulated rig; the truth the served camera
    logged for its frames."""
    data = fast_rig().model_dump(mode="json", exclude_none=True)
    data["sim"].update({"frame_source": "flame", "flame_voxels_per_mm": 1.0})
    rig = validate(RigConfig, data, "<flame-camera rig>")
    views = ", ".join(f"{{angle_deg = {a}, runs = {json.dumps(runs)}}}" for a in views_deg)
    (folder / "campaign.toml").write_text(
        PLAN.format(views=views, camera=camera, frames=frames) + SAVED_FORCING, encoding="utf-8"
    )
    save_setting(folder / "saved.toml", saved_setting(0.8))
    plan = load_plan(folder / "campaign.toml")
    with sim_bench(rig) as bench:
        acquisition = bench.acquisition(plan, folder)
        for view in plan.views:
            acquisition.run_view(view)
        return list(bench.model.frame_source.truth_log)


@pytest.fixture(scope="module")
def forced_runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("forced")
    return folder, record(folder, (-30.0, 30.0), ["forced"], "[camera]\nresolution = [256, 256]")


def test_the_truth_is_regenerated_from_the_run_file_as_the_camera_served_it(forced_runs):
    folder, log = forced_runs
    for angle in (-30.0, 30.0):
        path = CampaignLayout(folder).run_path(angle, "forced")
        truth = forced_run_truth(path, angle)
        with open_run(path) as f:
            frames = f["camera/frames"].shape[0]
        (served,) = [
            r for r in log if r.view_angle_deg == angle and r.times_s.size == frames and r.freq_hz > 0
        ]
        assert truth.freq_hz == pytest.approx(served.freq_hz)
        assert np.ptp(truth.coefficients, axis=0).min() > 0.1  # forced: the flame moves over the frames
        # equal up to the frame times measured from the exposure pulses (a fraction of a DAQ sample)
        np.testing.assert_allclose(truth.coefficients, served.coefficients, atol=0.01)


def test_truth_q_names_what_is_missing(forced_runs, capsys, tmp_path):
    folder, _ = forced_runs
    assert main(["sim", "truth-q", str(folder)]) == 2  # not processed: no processed/results.h5
    err = capsys.readouterr().err.strip()
    assert err.startswith("ctc: error: ") and "no results file" in err and len(err.splitlines()) == 1
    assert main(["sim", "truth-q", str(folder), "--results", str(tmp_path / "none.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ctc: error: ") and "none.h5': no such file" in err and len(err.splitlines()) == 1
    old = tmp_path / "forced.h5"  # a run recorded before the simulator's clock was kept
    shutil.copy(CampaignLayout(folder).run_path(30.0, "forced"), old)
    with h5py.File(old, "r+") as f:
        del f["daq"].attrs["simulated_trigger_time_s"]
    with pytest.raises(TruthUnavailableError, match="no frame times on the simulator's clock"):
        forced_run_truth(old, 30.0)


@pytest.mark.slow
def test_process_then_truth_q_prints_q_of_the_mean_and_every_phase_volume(tmp_path, capsys):
    views_deg = (-30.0, 0.0, 30.0)
    record(
        tmp_path, views_deg, ["calibration", "forced"], frames=200
    )  # frames well inside the pressure record
    out = tmp_path / "processed"
    config = tmp_path / "process.toml"  # the simulated rig's plate sits 25 mm up the burner axis
    config.write_text("[calibration]\nplacement_origin_mm = [0.0, 25.0, 0.0]\n", encoding="utf-8")
    assert (
        main(
            [
                "process",
                str(tmp_path),
                "--serial",
                "--phases",
                "4",
                "--config",
                str(config),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["sim", "truth-q", str(tmp_path), "--results", str(out / "results.h5")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["views_deg"] == list(views_deg) and 0 < result["frames"] <= len(views_deg) * 200
    assert len(result["q_bins"]) == 4
    # three views over 60 degrees gave 0.75 for the mean and for every phase (volumes out of the truth's
    # frame, the plate placed at the origin, gave 0.01)
    assert result["q_mean"] > 0.65, result
    assert result["q_bins_min"] > 0.6, result


def test_volumes_calibrated_with_the_plate_elsewhere_are_refused_naming_the_setting(tmp_path):
    with pytest.raises(TruthUnavailableError, match=r"placement_origin_mm = \[0\.0, 25\.0, 0\.0\]"):
        check_plate_placement(ProcessConfig().to_toml(), tmp_path / "results.h5")
    placed = ProcessConfig.model_validate({"calibration": {"placement_origin_mm": [0.0, 25.0, 0.0]}})
    check_plate_placement(
        placed.to_toml(), tmp_path / "results.h5"
    )  # the simulated rig's placement: accepted
