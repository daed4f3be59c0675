"""The campaign pipeline end to end on a small synthetic campaign whose flame is known."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest
from pipeline_setup import write_forced

from ctc.cli.main import main
from foundation.errors import CtcError
from foundation.layout import CampaignLayout, view_dir_name
from foundation.runfile import open_run
from reconstruction.averaging import frames_checksum
from reconstruction.pipeline import PipelineError, config_from_toml, dask_client, process_campaign
from reconstruction.pipeline.disk import needed_bytes
from reconstruction.pipeline.view_average import average_view
from reconstruction.pipeline.volumes import grid_of
from reconstruction.quality import quality
from sim.synthetic_campaign import SyntheticCampaign

SIM = SyntheticCampaign(views_deg=(-60.0, -30.0, 0.0, 30.0, 60.0), n_frames=360)


def _config(sim=SIM, **tables):
    text = sim.process_toml().replace("voxels_per_mm = 2.0", "voxels_per_mm = 1.5")
    for table, body in tables.items():
        text += f"\n[{table}]\n{body}\n"
    return config_from_toml(text)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    root = tmp_path_factory.mktemp("campaign")
    SIM.write(root)
    return root


@pytest.fixture(scope="module")
def processed(campaign, tmp_path_factory):
    out = tmp_path_factory.mktemp("out")
    result = process_campaign(campaign, out, _config())
    return out, result


def _circular_error_deg(a, b):
    return np.abs((a - b + 180.0) % 360.0 - 180.0)


def _true_phases(f):
    """Per view: (true time and flame phase of every frame, the phase and bin the pipeline gave it)."""
    out = {}
    for i, theta in enumerate(SIM.views_deg):
        g = f[f"views/phases/{view_dir_name(theta)}"]
        times = SIM.true_frame_times_s(i)
        out[theta] = (times, SIM.true_flame_phase_deg(times), g["phase_deg"][...], g["bin_index"][...])
    return out


def test_frame_phases_are_within_5_degrees_of_the_truth(processed):
    out, _ = processed
    with h5py.File(out / "results.h5") as f:
        for _, truth, phase, bins in _true_phases(f).values():
            ok = bins >= 0
            assert ok.sum() >= 0.9 * SIM.n_frames
            assert _circular_error_deg(phase[ok], truth[ok]).max() < 5.0


def test_every_phase_volume_matches_the_truth_of_its_frames(processed):
    out, result = processed
    grid = grid_of(_config())
    with h5py.File(out / "results.h5") as f:
        bins, mean = f["volumes/bins"][...], f["volumes/mean"][...]
        phases = _true_phases(f)
    assert bins.shape == (12, *grid.shape)
    truths = [
        SIM.truth(grid, np.concatenate([t[b == k] for t, _, _, b in phases.values()])) for k in range(12)
    ]
    qs = [quality(bins[k], truths[k]) for k in range(12)]
    assert min(qs) >= 0.9, qs
    used = np.concatenate([t[b >= 0] for t, _, _, b in phases.values()])
    assert quality(mean, SIM.truth(grid, used)) >= 0.9
    # each volume is closer to its own bin's truth than to the opposite phase's (not 12 copies of the mean)
    assert all(quality(bins[k], truths[(k + 6) % 12]) < qs[k] for k in range(12))
    # and the total heat release cycles as the truth's does (one image scale for all phases)
    recon, true = bins.sum(axis=(1, 2, 3)), np.array([t.sum() for t in truths])
    assert np.corrcoef(recon, true)[0, 1] > 0.95


def test_results_file_holds_grid_cameras_counts_modes_and_provenance(processed, campaign):
    out, result = processed
    assert result.views_used_deg == list(SIM.views_deg) and result.arc_deg == 120.0 and not result.skipped
    with h5py.File(out / "results.h5") as f:
        assert f.attrs["arc_deg"] == 120.0
        assert f["grid"].attrs["voxels_per_mm"] == 1.5 and f["grid/x_mm"].attrs["units"] == "mm"
        assert sorted(f["cameras"]) == sorted(view_dir_name(t) for t in SIM.views_deg)
        assert all(f["cameras"][name].attrs["rms_px"] < 0.3 for name in f["cameras"])
        assert f["cameras/view_+000.0/residuals_px"].shape == (f["cameras/view_+000.0"].attrs["n_points"],)
        counts = f["views/counts"][...]
        assert counts.shape == (5, 12) and np.all(counts > 20)
        assert np.all(counts.sum(axis=1) + f["views/n_ill_defined"][...] == SIM.n_frames)
        sr = f["modes/spin_ratio"][...]
        np.testing.assert_allclose(
            sr, (SIM.a_plus_pa - SIM.a_minus_pa) / (SIM.a_plus_pa + SIM.a_minus_pa), atol=0.03
        )
        np.testing.assert_allclose(f["modes/a_plus_pa"][...], SIM.a_plus_pa, rtol=0.03)
        assert np.all(np.isfinite(f["modes/nodal_drift_rad_s"][...]))
        prov = f["provenance"].attrs
        assert prov["package_version"] and "[phase]" in prov["config_toml"]
        checksums = json.loads(prov["input_checksums_json"])
        with open_run(CampaignLayout(campaign).run_path(0.0, "forced")) as run:
            assert checksums["view_+000.0"] == frames_checksum(run["camera/frames"][...])
        left, right = f["symmetry/left"][...], f["symmetry/right"][...]
        # the flame's two halves are out of step by the phase gradient across X: their cycles peak apart
        assert np.argmax(left) != np.argmax(right)
    for name in ("pressure_sr", "phase_slices_xy", "phase_overhead", "symmetry", "mean_slices"):
        assert (out / f"{name}.png").stat().st_size > 10_000
    assert len(result.figures) == 5


def test_streaming_averages_match_an_in_memory_reference(processed, campaign):
    path = CampaignLayout(campaign).run_path(30.0, "forced")
    avg = average_view(30.0, str(path), _config().to_toml(), None)
    with open_run(path) as run:
        frames = run["camera/frames"][...].astype(np.float64)
    # no dark, background or flat runs: of the chain only the clip to 0.01 counts runs (float32 images)
    assert avg.preprocess["image_steps"] == ["clip"] and avg.preprocess["frame_steps"] == []
    for k in range(12):
        reference = np.maximum(frames[avg.bin_index == k].mean(axis=0), 0.01)
        np.testing.assert_allclose(avg.bin_means[k], reference, rtol=1e-6)
    np.testing.assert_allclose(avg.mean, np.maximum(frames[avg.bin_index >= 0].mean(axis=0), 0.01), rtol=1e-6)
    assert avg.counts.sum() == (avg.bin_index >= 0).sum() and not avg.reused


def test_a_second_run_reuses_every_finished_piece(processed, campaign):
    out, first = processed
    with h5py.File(out / "results.h5") as f:
        before = f["volumes/bins"][...]
    again = process_campaign(campaign, out, _config(output="figures = false"))
    assert again.computed == [] and len(again.reused) == 5 + 13
    with h5py.File(out / "results.h5") as f:
        np.testing.assert_array_equal(f["volumes/bins"][...], before)
    # a changed reconstruction setting redoes the volumes but not the averages
    changed = process_campaign(
        campaign,
        out,
        _config(output="figures = false").model_copy(
            update={"reconstruction": _config().reconstruction.model_copy(update={"iterations": 1})}
        ),
    )
    assert all(p.startswith("volume") for p in changed.computed) and len(changed.computed) == 13
    assert all(p.startswith("average") for p in changed.reused)


def test_dask_local_cluster_equals_the_serial_path(campaign, tmp_path):
    config = _config(output="figures = false").model_copy()
    config.phase.bins = 4
    config.reconstruction.iterations = 2
    serial = process_campaign(campaign, tmp_path / "serial", config)
    with dask_client() as client:
        assert client.scheduler.address.startswith("inproc://")
        distributed = process_campaign(campaign, tmp_path / "dask", config, client=client)
    assert serial.views_used_deg == distributed.views_used_deg
    with h5py.File(tmp_path / "serial/results.h5") as a, h5py.File(tmp_path / "dask/results.h5") as b:
        for name in ("volumes/mean", "volumes/bins", "views/counts"):
            np.testing.assert_allclose(b[name][...], a[name][...], rtol=1e-6)


def test_missing_view_bad_pressure_and_view_without_calibration_are_reported_and_skipped(campaign, tmp_path):
    root = tmp_path / "partial_campaign"
    layout, source = CampaignLayout(root), CampaignLayout(campaign)
    for theta in (-60.0, -30.0, 0.0):
        layout.view_dir(theta).mkdir(parents=True)
        for kind in ("calibration", "forced"):
            os.symlink(source.run_path(theta, kind), layout.run_path(theta, kind))
    layout.view_dir(60.0).mkdir()  # +60: no calibration
    os.symlink(source.run_path(60.0, "forced"), layout.run_path(60.0, "forced"))
    layout.view_dir(30.0).mkdir()  # +30: its pressure record ends before its frames
    os.symlink(source.run_path(30.0, "calibration"), layout.run_path(30.0, "calibration"))
    write_forced(layout.run_path(30.0, "forced"), pressure_s=0.02)
    config = _config(output="figures = false", views=f"expected_deg = {[*SIM.views_deg, 90.0]}")
    config.phase.bins = 2
    config.reconstruction.iterations = 1
    result = process_campaign(root, tmp_path / "out", config)
    reasons = {s.angle_deg: s.reason for s in result.skipped}
    assert "view missing" in reasons[90.0] and "no calibration images" in reasons[60.0]
    assert "is shorter than the frames" in reasons[30.0]
    assert result.views_used_deg == [-60.0, -30.0, 0.0] and result.arc_deg == 60.0
    with h5py.File(tmp_path / "out/results.h5") as f:
        skipped = json.loads(f["views"].attrs["skipped_json"])
        assert {s["view_angle_deg"] for s in skipped} == {30.0, 60.0, 90.0}


def test_views_failing_the_residual_limit_are_dropped_and_too_few_left_is_an_error(campaign, tmp_path):
    config = _config()
    config.calibration.residual_limit_px = 1e-6
    with pytest.raises(
        PipelineError,
        match=r"0 usable views.*calibration RMS residual .* exceeds calibration.residual_limit_px",
    ):
        process_campaign(campaign, tmp_path / "out", config)
    with pytest.raises(PipelineError, match="does not exist"):
        process_campaign(tmp_path / "nowhere", tmp_path / "out", config)


def test_cli_process_prints_a_summary_and_reuses_the_cache(processed, campaign, tmp_path, capsys):
    out, _ = processed
    config = tmp_path / "process.toml"
    config.write_text(_config(output="figures = false").to_toml())
    assert main(["process", str(campaign), "--config", str(config), "--out", str(out), "--serial"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["computed"] == [] and summary["arc_deg"] == 120.0 and len(summary["frames_per_bin"]) == 12
    assert main(["process", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o"), "--serial"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["process", str(campaign), "--phases", "0", "--serial"]) == 2
    assert "argument --phases: '0': must be in 1..360" in capsys.readouterr().err


def test_a_view_takes_its_camera_from_a_file_without_calibration_runs(campaign, tmp_path):
    from reconstruction.cameras.io import read_camera_h5, save_camera_json
    from reconstruction.pipeline.config import load_process_config

    root = tmp_path / "campaign"
    layout, source = CampaignLayout(root), CampaignLayout(campaign)
    for theta in SIM.views_deg:
        layout.view_dir(theta).mkdir(parents=True)
        os.symlink(source.run_path(theta, "forced"), layout.run_path(theta, "forced"))
        if theta != 60.0:  # +60 has no calibration run: its camera comes from a file
            os.symlink(source.run_path(theta, "calibration"), layout.run_path(theta, "calibration"))
    (tmp_path / "cams").mkdir()
    save_camera_json(SIM.camera(60.0), tmp_path / "cams" / "theta+60.json")
    text = (
        _config(output="figures = false")
        .to_toml()
        .replace(
            "camera_files = []",
            'camera_files = [{view_angle_deg = 60.0, file = "cams/theta+60.json"},\n'
            '                {view_angle_deg = -60.0, file = "cams/missing.json"}]',
        )
    )
    (tmp_path / "process.toml").write_text(text)
    config = load_process_config(tmp_path / "process.toml")  # the file names resolve against its folder
    config.phase.bins = 2
    config.reconstruction.iterations = 1
    result = process_campaign(root, tmp_path / "out", config)
    assert result.views_used_deg == [-30.0, 0.0, 30.0, 60.0]
    assert "camera file" in {s.angle_deg: s.reason for s in result.skipped}[-60.0]
    probe = np.array([[0.0, 20.0, 0.0], [5.0, 30.0, -5.0]])
    with h5py.File(result.results_path) as f:
        stored = read_camera_h5(f[f"cameras/{view_dir_name(60.0)}"])
        np.testing.assert_allclose(stored.project(probe), SIM.camera(60.0).project(probe), atol=1e-9)
        assert np.isnan(f[f"cameras/{view_dir_name(60.0)}"].attrs["rms_px"])


def test_two_camera_files_for_one_view_are_refused():
    with pytest.raises(CtcError, match="view_angle_deg = 30 has more than one camera file"):
        config_from_toml(
            '[[calibration.camera_files]]\nview_angle_deg = 30\nfile = "a.json"\n'
            '[[calibration.camera_files]]\nview_angle_deg = 30.0\nfile = "b.json"\n'
        )


def test_the_disk_estimate_covers_the_output_and_the_cache_holds_no_copy_of_the_frames(campaign, processed):
    out, result = processed
    layout = CampaignLayout(campaign)
    forced = [layout.run_path(a, "forced") for a in result.views_used_deg]
    written = sum(p.stat().st_size for p in out.rglob("*.h5"))
    estimate = needed_bytes(forced, _config())
    assert written <= estimate < 3 * written
    with h5py.File(forced[0], "r") as f:
        frames = f["camera/frames"].size
    sizes: dict[str, int] = {}

    def note(name, obj):
        if isinstance(obj, h5py.Dataset):
            sizes[name] = obj.size

    for piece in (out / "cache").glob("*.h5"):
        sizes.clear()
        with h5py.File(piece, "r") as f:
            f.visititems(note)
        assert max(sizes.values(), default=0) < frames, piece.name
