"""Pipeline inputs without a full campaign: frame phases of a forced run, refusals, config, scheduler."""

from __future__ import annotations

import numpy as np
import pytest
from pipeline_setup import SIM, write_forced

from foundation.errors import ConfigError
from foundation.run_reader import RunReader
from reconstruction.pipeline import PipelineError, ViewSkipped, config_from_toml, dask_client
from reconstruction.pipeline.config import PhaseSection, ProcessConfig
from reconstruction.pipeline.scheduler import is_loopback
from reconstruction.pipeline.view_phase import run_phases
from sim.synthetic_campaign import SyntheticCampaign


def _circular_error_deg(a, b):
    return np.abs((a - b + 180.0) % 360.0 - 180.0)


@pytest.mark.parametrize("reference", ["pressure", "drive_fit"])
def test_frame_phase_follows_the_true_flame_phase_with_filter_delay_and_drift(tmp_path, reference):
    path = write_forced(tmp_path / "forced.h5")
    with RunReader(path) as f:
        vp = run_phases(f, PhaseSection(reference=reference, freq_hz=SIM.freq_hz), str(path))
    truth = SIM.true_flame_phase_deg(SIM.true_frame_times_s(0))
    ok = vp.bin_index >= 0
    assert ok.sum() > 0.9 * SIM.n_frames
    err = _circular_error_deg(vp.phases.phase_deg[ok], truth[ok])
    # the analytic phase follows the mode's wander; one fitted sinusoid cannot (a+/a- and the drift move it)
    assert err.max() < (5.0 if reference == "pressure" else 60.0)
    assert vp.delay_deg == pytest.approx(SIM.acoustic_delay_deg, abs=1e-9)
    # the filter delay matters: without it the phase is hundreds of degrees off
    delay_deg = 360 * SIM.freq_hz * SIM.filter_delay_samples / SIM.sample_rate_hz
    assert delay_deg > 200


def test_ignoring_the_filter_delay_would_be_caught(tmp_path):
    path = write_forced(tmp_path / "forced.h5")
    with RunReader(path) as f:
        vp = run_phases(f, PhaseSection(), str(path))
    truth = SIM.true_flame_phase_deg(SIM.true_frame_times_s(0))
    ok = vp.bin_index >= 0
    assert _circular_error_deg(vp.phases.phase_deg[ok], truth[ok]).max() < 5.0  # freq estimated here
    wrong = np.mod(
        vp.phases.phase_deg[ok] + 360 * SIM.freq_hz * SIM.filter_delay_samples / SIM.sample_rate_hz, 360
    )
    assert _circular_error_deg(wrong, truth[ok]).min() > 30.0


def test_nodal_bins_follow_the_turning_nodal_line(tmp_path):
    sim = SyntheticCampaign(n_frames=1500, nodal_drift_rad_s=100.0)
    path = write_forced(tmp_path / "forced.h5", sim)
    with RunReader(path) as f:
        vp = run_phases(f, PhaseSection(bins=4, nodal_bins=3, freq_hz=sim.freq_hz), str(path))
    assert vp.n_bins == 12
    nodal = vp.bin_index[vp.bin_index >= 0] % 3
    # the line turns through 180 deg in 31 ms: about 5 turns in the record, each nodal bin a third of it
    np.testing.assert_allclose(np.bincount(nodal, minlength=3) / nodal.size, 1 / 3, atol=0.07)
    # and in the direction of the drift: the nodal bin advances (mod 3) from one interval to the next
    steps = np.diff(nodal[::100]) % 3
    assert np.all(steps != 2)
    assert np.all(vp.bin_index[vp.bin_index >= 0] // 3 == vp.phases.bin_index[vp.bin_index >= 0])


def test_pressure_shorter_than_the_frames_is_refused(tmp_path):
    path = write_forced(tmp_path / "forced.h5", pressure_s=0.02)
    with (
        RunReader(path) as f,
        pytest.raises(ViewSkipped, match="pressure record .* is shorter than the frames"),
    ):
        run_phases(f, PhaseSection(), str(path))


def test_wrong_units_are_refused(tmp_path):
    path = write_forced(tmp_path / "forced.h5", pressure_units="kPa")
    with (
        RunReader(path) as f,
        pytest.raises(ViewSkipped, match=r"/daq/pressure_pa has units = 'kPa', expected 'Pa'"),
    ):
        run_phases(f, PhaseSection(), str(path))


def test_missing_pulses_and_unknown_reference_are_refused(tmp_path):
    path = write_forced(tmp_path / "a.h5", pulses=False)
    with RunReader(path) as f, pytest.raises(ViewSkipped, match="no exposure pulses"):
        run_phases(f, PhaseSection(), str(path))
    path = write_forced(tmp_path / "b.h5", names=("A", "B", "C"))
    with RunReader(path) as f, pytest.raises(ViewSkipped, match="reference_sensor = 'P1' is not among"):
        run_phases(f, PhaseSection(), str(path))


def test_config_defaults_round_trip_and_refusals():
    config = ProcessConfig()
    assert config.phase.bins == 12 and config.reconstruction.method == "mart"
    assert config_from_toml(config.to_toml()) == config
    with pytest.raises(ConfigError, match="unknown key 'phase.bin'"):
        config_from_toml("[phase]\nbin = 12\n")
    with pytest.raises(ConfigError, match="reconstruction.relaxation = 3.0"):
        config_from_toml("[reconstruction]\nrelaxation = 3.0\n")
    with pytest.raises(ConfigError, match="reconstruction.skip_below = 1.0"):
        config_from_toml("[reconstruction]\nskip_below = 1.0\n")
    with pytest.raises(ConfigError, match="grid.x_mm"):
        config_from_toml("[grid]\nx_mm = [5.0, -5.0]\n")
    with pytest.raises(ConfigError, match="calibration.plate = 'nope'|known plates"):
        config_from_toml('[calibration]\nplate = "nope"\n')
    other = config_from_toml("[phase]\nbins = 6\n")
    assert other.digest("phase") != config.digest("phase") and other.digest("grid") == config.digest("grid")


def test_scheduler_off_loopback_needs_tls():
    assert (
        is_loopback("tcp://127.0.0.1:8786") and is_loopback("localhost:8786") and is_loopback("tls://[::1]:1")
    )
    assert not is_loopback("tcp://10.0.0.5:8786") and not is_loopback("scheduler.example.org:8786")
    with (
        pytest.raises(PipelineError, match="not on loopback: use a tls:// address"),
        dask_client("tcp://10.0.0.5:8786"),
    ):
        pass


@pytest.mark.integration  # it reconstructs: the projector kernels' cold compile is out of the quick loop
def test_the_skip_below_setting_reaches_the_reconstruction_and_its_cache_key():
    """``[reconstruction] skip_below``: faint first-guess voxels stay zero in the piece's volume."""
    from recon_setup import arc_cameras

    from reconstruction import ConicalSheetPhantom, Grid
    from reconstruction.pipeline.volumes import reconstruct_piece, volume_key
    from sim.render import render

    grid = Grid((-3, 3), (-3, 3), (-3, 3), voxels_per_mm=3)
    cams = arc_cameras(4, 120.0, image_shape=(100, 100))
    truth = ConicalSheetPhantom().scaled(0.5).sample(grid)
    images = [np.maximum(im, 1e-3 * im.max()) for im in render(truth, grid, cams)]
    zeros = {}
    for skip in (0.0, 0.2):
        config = ProcessConfig.model_validate({
            "grid": {"x_mm": [-3.0, 3.0], "y_mm": [-3.0, 3.0], "z_mm": [-3.0, 3.0], "voxels_per_mm": 3.0},
            "reconstruction": {"smooth_sigma_voxels": 0.0, "skip_below": skip},
        })  # fmt: skip
        volume, _ = reconstruct_piece("mean", images, [c.to_dict() for c in cams], config.to_toml(), None)
        zeros[skip] = (np.count_nonzero(volume == 0), volume_key("mean", ["a"], [], 1.0, config))
    assert zeros[0.2][0] > zeros[0.0][0] + 100 and zeros[0.2][1] != zeros[0.0][1]
