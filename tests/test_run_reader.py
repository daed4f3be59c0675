"""The typed run-file reader against the writer: round trips, and clear refusals of bad files."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from foundation.errors import RunFileError
from foundation.run_reader import RunReader, mean_frame
from foundation.runfile import RunWriter, partial_path

RATE_HZ = 51200.0
NAMES = ("P1", "P2", "P3")


def _write(path, *, frames=7, pressure_units="Pa", complete=True):
    rng = np.random.default_rng(3)
    images = rng.integers(0, 4096, (frames, 5, 6)).astype(np.uint16)
    pressure = rng.normal(0.0, 100.0, (900, 3)).astype(np.float32)
    exposure = (np.arange(900) % 20 < 5).astype(np.float32) * 5.0
    writer = RunWriter(path, "forced", view_angle_deg=-30.0, rig_toml="[rig]\n", run_toml="[run]\n")
    writer.create_frames(5, 6, 12, frame_rate_hz=10000.0, shutter_s=5e-5)
    writer.append_frames(images[:4], np.arange(4) / 1e4)
    writer.append_frames(images[4:], np.arange(4, frames) / 1e4)
    writer.write_dataset("daq/pressure_pa", pressure, pressure_units)
    writer.write_dataset("daq/exposure_v", exposure, "V")
    writer.set_attrs("daq", sample_rate_hz=RATE_HZ, filter_delay_samples=38.4, sensor_names=list(NAMES),
                     sensor_angles_deg=np.array([0.0, 120.0, 240.0]))  # fmt: skip
    writer.set_attrs("forcing", freq_hz=955.0)
    if complete:
        writer.complete()
    else:
        writer.abort("operator stop")
    return images, pressure, exposure


def test_a_written_run_reads_back_as_typed_records(tmp_path):
    path = tmp_path / "forced.h5"
    images, pressure, exposure = _write(path)
    with RunReader(path) as run:
        meta = run.metadata()
        assert (meta.kind, meta.status, meta.view_angle_deg, meta.format_version) == (
            "forced",
            "complete",
            -30.0,
            "1.0",
        )
        assert (meta.rig_toml, meta.run_toml, meta.invalid_reasons, meta.abort_reason) == (
            "[rig]\n",
            "[run]\n",
            (),
            "",
        )
        assert meta.start_utc.endswith("Z") and meta.end_utc >= meta.start_utc
        assert run.state().complete and run.state().readable
        frames = run.frames()
        assert isinstance(frames.data, h5py.Dataset)  # left on disk, read on demand
        assert (frames.count, frames.image_shape, frames.bit_depth) == (7, (5, 6), 12)
        assert frames.settings["frame_rate_hz"] == 10000.0
        chunks = list(frames.chunks(3))
        assert [start for start, _ in chunks] == [0, 3, 6] and max(len(c) for _, c in chunks) == 3
        np.testing.assert_array_equal(np.concatenate([c for _, c in chunks]), images)
        np.testing.assert_allclose(frames.mean_counts(chunk_frames=2), images.mean(axis=0))
        recorded = run.pressure()
        np.testing.assert_array_equal(recorded.pressure_pa, pressure.astype(np.float64))
        assert recorded.sensor_names == NAMES and recorded.sample_rate_hz == RATE_HZ
        np.testing.assert_array_equal(recorded.sensor("P2"), pressure[:, 1])
        assert recorded.t0_s == pytest.approx(-38.4 / RATE_HZ)
        times = run.timestamps()
        np.testing.assert_allclose(times.frame_time_s, np.arange(7) / 1e4)
        np.testing.assert_array_equal(times.exposure_v, exposure)
        assert run.group_attrs("forcing") == {"freq_hz": 955.0}
        sums = run.checksums()
        assert sums.ok and "/camera/frames" in sums.stored


def test_an_aborted_run_is_refused_unless_partial_runs_are_allowed(tmp_path):
    path = tmp_path / "forced.h5"
    _write(path, complete=False)
    with pytest.raises(RunFileError, match=r"forced\.h5\.partial is aborted.*only a complete run"):
        RunReader(partial_path(path))
    with RunReader(partial_path(path), allow_partial=True) as run:
        assert run.state().status == "aborted" and run.metadata().abort_reason == "operator stop"
        assert run.metadata().status == "aborted"


def test_a_damaged_file_names_itself_and_what_is_wrong(tmp_path):
    path = tmp_path / "forced.h5"
    path.write_bytes(b"\x89HDF\r\n" + bytes(200))
    with pytest.raises(RunFileError, match=r"forced\.h5 is partial \(HDF5 cannot open it"):
        RunReader(path)
    with pytest.raises(RunFileError, match=r"forced\.h5 cannot be read: HDF5 cannot open it"):
        RunReader(path, allow_partial=True)


def test_missing_or_mis_stated_datasets_are_named(tmp_path):
    path = tmp_path / "forced.h5"
    _write(path, pressure_units="kPa")
    with RunReader(path) as run:
        with pytest.raises(
            RunFileError, match=r"forced\.h5: /daq/pressure_pa has units = 'kPa', expected 'Pa'"
        ):
            run.pressure()
        with pytest.raises(RunFileError, match=r"forced\.h5: no /camera/flat_level dataset"):
            run.dataset("camera/flat_level")
        with pytest.raises(RunFileError, match=r"forced\.h5: /mfc has no flow_slpm attribute"):
            run.attr("mfc", "flow_slpm")
    with pytest.raises(RunFileError, match=r"a 'forced' run; a calibration run is needed"):
        RunReader(path, kinds=("calibration",))
    empty = tmp_path / "dark.h5"
    _write(empty, frames=0)
    with (
        RunReader(empty) as run,
        pytest.raises(RunFileError, match=r"dark\.h5: /camera/frames holds no frames"),
    ):
        run.frames()


def test_bytes_changed_after_close_show_in_the_checksums(tmp_path):
    path = tmp_path / "forced.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        f["daq/pressure_pa"][0, 0] += 1.0
    with RunReader(path) as run:
        sums = run.checksums()
    assert not sums.ok and sums.problems == ("/daq/pressure_pa: contents changed since the run was closed",)


def test_mean_frame_streams_any_chunk_size(tmp_path):
    path = tmp_path / "forced.h5"
    images, _, _ = _write(path, frames=5)
    with RunReader(path) as run:
        means = [mean_frame(run.frames().data, chunk) for chunk in (1, 2, 16)]
    for mean in means:
        np.testing.assert_allclose(mean, images.mean(axis=0))
