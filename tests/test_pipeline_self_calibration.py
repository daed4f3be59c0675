"""The campaign pipeline's self-calibration option, and `ctc self-calibrate` on a processed campaign."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from ctc.cli.main import main
from foundation.layout import view_dir_name
from reconstruction.cameras.io import read_camera_h5, write_camera_h5
from reconstruction.pipeline import config_from_toml, process_campaign
from reconstruction.pipeline.self_calibration_step import summary_of
from reconstruction.self_calibration.correction import CorrectedCamera, ImageCorrection
from sim.synthetic_campaign import SyntheticCampaign

SIM = SyntheticCampaign(views_deg=(-60.0, -30.0, 0.0, 30.0, 60.0), n_frames=240)
VPM = 3.0  # judging voxels of 1.3 px (4 px/mm); at 1.5 voxels/mm (2.7 px) the judges are too coarse
PROBE = np.array([[0.0, 5.0, 0.0], [3.0, 12.0, -2.0]])


def _config(enabled: bool):
    text = SIM.process_toml().replace("voxels_per_mm = 2.0", "voxels_per_mm = 1.5")
    text += f"\n[self_calibration]\nenabled = {str(enabled).lower()}\nvoxels_per_mm = {VPM}\n"
    text += "\n[output]\nfigures = false\n"  # 2.4 s of matplotlib per run; the figures have their own tests
    return config_from_toml(text)


@pytest.fixture(scope="module")
def processed(tmp_path_factory):
    root = tmp_path_factory.mktemp("campaign")
    SIM.write(root)
    out = tmp_path_factory.mktemp("out")
    return root, out, process_campaign(root, out, _config(True))


def test_self_calibration_is_off_by_default():
    assert config_from_toml(SIM.process_toml()).self_calibration.enabled is False


def test_the_pipeline_stores_corrected_cameras_their_summary_and_the_mean_images(processed):
    _, out, result = processed
    summary = summary_of(result.results_path)
    assert summary is not None and len(summary["views"]) == len(SIM.views_deg)
    with h5py.File(result.results_path, "r") as f:
        for theta in SIM.views_deg:
            name = view_dir_name(theta)
            cam = read_camera_h5(f[f"cameras/{name}"])
            assert isinstance(cam, CorrectedCamera)
            assert "disparity_before_px" in cam.record
            # calibrated from rendered plates, the cameras are good (0.02 px): self-calibration keeps them
            true = SIM.camera(theta)
            assert np.abs(cam.project(PROBE) - true.project(PROBE)).max() < 0.05
            image = f[f"views/{name}/mean_image"]
            assert image.shape == SIM.image_shape and image.attrs["units"].startswith("counts")
        assert f["self_calibration/views/0/disparity_after/disparity_px"].attrs["units"].startswith("px")
    assert len(list((out / "cache").glob("self_calibration-*.h5"))) == 1


def test_a_second_run_reuses_the_self_calibration(processed):
    root, out, result = processed
    with h5py.File(result.results_path, "r") as f:
        first = [read_camera_h5(f[f"cameras/{view_dir_name(t)}"]).project(PROBE) for t in SIM.views_deg]
    again = process_campaign(root, out, _config(True))
    assert not any(c.startswith("volume") for c in again.computed)  # the volume keys follow the same cameras
    with h5py.File(again.results_path, "r") as f:
        for theta, proj in zip(SIM.views_deg, first, strict=True):
            np.testing.assert_allclose(
                read_camera_h5(f[f"cameras/{view_dir_name(theta)}"]).project(PROBE), proj
            )


def test_a_changed_correction_chain_self_calibrates_again(processed, tmp_path):
    root, out, _ = processed
    before = set((out / "cache").glob("self_calibration-*.h5"))
    config = _config(True)
    config.preprocess.clip_epsilon_counts = 0.02  # other mean images: the old result must not be reused
    process_campaign(root, out, config)
    assert len(set((out / "cache").glob("self_calibration-*.h5")) - before) == 1


def test_cli_self_calibrates_a_processed_campaign(processed, capsys):
    _, out, _ = processed
    assert main(["self-calibrate", str(out), "--max-rounds", "0", "--voxels-per-mm", "1.5"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert len(printed["views"]) == len(SIM.views_deg) and printed["rounds"] == 0
    with h5py.File(out / "self_calibration.h5", "r") as f:
        assert json.loads(f.attrs["summary"])["rounds"] == 0
        assert isinstance(read_camera_h5(f["views/0/camera"]), CorrectedCamera)


def test_cli_finds_the_results_in_the_default_output_folder_of_ctc_process(processed, tmp_path, capsys):
    _, _, result = processed
    (tmp_path / "processed").mkdir()
    (tmp_path / "processed" / "results.h5").write_bytes(result.results_path.read_bytes())
    assert main(["self-calibrate", str(tmp_path), "--max-rounds", "0", "--voxels-per-mm", "1.5"]) == 0
    captured = capsys.readouterr()
    assert len(json.loads(captured.out)["views"]) == len(SIM.views_deg)
    assert (
        "\nself-calibration before correcting: disparity RMS mean" in "\n" + captured.err
    )  # progress on stderr
    assert (tmp_path / "self_calibration.h5").exists()


@pytest.mark.slow  # 9 s: three leave-one-out measurements on 60^3 voxels; a shift is corrected in the
# fast suite by tests/test_self_calibration.py (both criteria), the CLI on this campaign is tested above
def test_cli_corrects_a_shifted_view_of_a_processed_campaign(processed, tmp_path, capsys):
    _, out, result = processed
    results = tmp_path / "results.h5"
    results.write_bytes(result.results_path.read_bytes())
    name = view_dir_name(0.0)
    with h5py.File(results, "a") as f:
        base = read_camera_h5(f[f"cameras/{name}"]).base
        angle = f[f"cameras/{name}"].attrs["view_angle_deg"]
        del f[f"cameras/{name}"]
        group = write_camera_h5(
            f.create_group(f"cameras/{name}"),
            CorrectedCamera(base, ImageCorrection.shift(SIM.image_shape, 1.5, 0.0)),
        )
        group.attrs["view_angle_deg"] = angle
    assert (
        main(
            [
                "self-calibrate",
                str(tmp_path),
                "--results",
                str(results),
                "--correction-order",
                "0",
                "--voxels-per-mm",
                str(VPM),
            ]
        )
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert printed["rounds"] >= 1
    with h5py.File(tmp_path / "self_calibration.h5", "r") as f:
        for k, theta in enumerate(SIM.views_deg):
            cam = read_camera_h5(f[f"views/{k}/camera"])
            error = np.abs(cam.project(PROBE) - SIM.camera(theta).project(PROBE)).max()
            # 1.5 px found; with five views the judges' v floor of the middle view is about 0.15 px
            assert error < (0.2 if theta == 0.0 else 0.05)
