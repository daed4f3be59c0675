"""Run files: round trip, partial and aborted runs, SIGKILL during writing, campaign layout."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from foundation.errors import RunFileError
from foundation.layout import CampaignLayout, view_dir_name
from foundation.runfile import RUN_KINDS, RunExistsError, RunWriter, inspect_run, open_run, partial_path

REPO = Path(__file__).resolve().parents[1]


def _write_complete(path: Path, n_frames: int = 3, **kwargs) -> np.ndarray:
    frames = np.random.default_rng(0).integers(0, 4096, size=(n_frames, 6, 8), dtype=np.uint16)
    with RunWriter(
        path, "unforced", view_angle_deg=-30.0, rig_toml="name = 'x'", run_toml="frames = 3", **kwargs
    ) as run:
        run.create_frames(6, 8, 12, frame_rate_hz=100.0)
        run.begin_streaming()
        run.append_frames(frames[:2], [0.0, 0.01])
        run.append_frames(frames[2:], [0.02])
        run.log_event("recorded")
    return frames


@pytest.mark.parametrize("swmr", [False, True])
def test_round_trip(tmp_path, swmr):
    path = tmp_path / "unforced.h5"
    frames = _write_complete(path, swmr=swmr)
    assert not partial_path(path).exists()
    info = inspect_run(path)
    assert info.complete and info.kind == "unforced" and info.readable
    with open_run(path) as f:
        assert f.attrs["format_version"] == "1.0"
        assert f.attrs["view_angle_deg"] == -30.0
        assert f.attrs["rig_toml"] == "name = 'x'"
        assert f.attrs["start_utc"] <= f.attrs["end_utc"]
        np.testing.assert_array_equal(f["camera/frames"][...], frames)
        assert f["camera/frames"].attrs["units"] == "counts"
        assert f["camera/frames"].attrs["bit_depth"] == 12
        np.testing.assert_allclose(f["camera/frame_time_s"][...], [0.0, 0.01, 0.02])
        assert f["camera/frame_time_s"].attrs["units"] == "s"
        assert f["camera"].attrs["frame_rate_hz"] == 100.0
        messages = [m.decode() for m in f["events/message"][...]]
        assert (
            messages[0].startswith("run started")
            and "recorded" in messages
            and messages[-1] == "run complete"
        )


def test_datasets_carry_units(tmp_path):
    path = tmp_path / "forced.h5"
    with RunWriter(path, "forced", view_angle_deg=0.0) as run:
        run.write_dataset(
            "daq/pressure_pa", np.zeros((10, 3), np.float32), "Pa", sensor_names=["P1", "P2", "P3"]
        )
        run.set_attrs("daq", sample_rate_hz=51200.0)
    with open_run(path) as f:
        assert f["daq/pressure_pa"].attrs["units"] == "Pa"
        assert list(f["daq/pressure_pa"].attrs["sensor_names"]) == ["P1", "P2", "P3"]
        assert f["daq"].attrs["sample_rate_hz"] == 51200.0


def test_exception_marks_the_run_aborted_and_keeps_it_partial(tmp_path):
    path = tmp_path / "forced.h5"
    with pytest.raises(KeyboardInterrupt):
        with RunWriter(path, "forced") as run:
            run.create_frames(4, 4, 12)
            run.append_frames(np.ones((2, 4, 4)))
            raise KeyboardInterrupt
    assert not path.exists()
    info = inspect_run(partial_path(path))
    assert info.status == "aborted" and info.attrs["abort_reason"] == "KeyboardInterrupt"
    with pytest.raises(RunFileError, match="aborted"):
        with open_run(partial_path(path)):
            pass
    with open_run(partial_path(path), allow_partial=True) as f:
        assert f["camera/frames"].shape == (2, 4, 4)


def test_complete_run_is_never_overwritten_and_partial_is_rewritten(tmp_path):
    path = tmp_path / "unforced.h5"
    _write_complete(path)
    with pytest.raises(RunExistsError):
        RunWriter(path, "unforced")
    RunWriter(tmp_path / "dark.h5", "dark").abort("test")
    with RunWriter(tmp_path / "dark.h5", "dark") as run:  # resume: rewritten from the start
        run.log_event("second attempt")
    assert not partial_path(tmp_path / "dark.h5").exists()
    with open_run(tmp_path / "dark.h5") as f:
        assert "test" not in " ".join(m.decode() for m in f["events/message"][...])
    _write_complete(path, overwrite=True)


def test_bad_inputs_are_refused(tmp_path):
    with pytest.raises(RunFileError, match="run kind 'hot'"):
        RunWriter(tmp_path / "x.h5", "hot")
    with RunWriter(tmp_path / "x.h5", "dark") as run:
        run.create_frames(2, 2, 8)
        with pytest.raises(RunFileError, match="8-bit range"):
            run.append_frames(np.full((1, 2, 2), 300))
        with pytest.raises(RunFileError, match="do not match"):
            run.append_frames(np.zeros((1, 3, 2)))
    with pytest.raises(RunFileError, match="no run file"):
        inspect_run(tmp_path / "missing.h5")


def test_a_final_name_file_not_marked_complete_is_reported(tmp_path):
    path = tmp_path / "flat.h5"
    with h5py.File(path, "w") as f:
        f.attrs["status"] = "partial"
        f.attrs["kind"] = "flat"
    info = inspect_run(path)
    assert info.status == "partial" and info.error == "not marked complete"


def test_garbage_file_is_partial_and_unreadable(tmp_path):
    path = partial_path(tmp_path / "forced.h5")
    path.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    info = inspect_run(path)
    assert info.status == "partial" and not info.readable and "HDF5 cannot open" in info.error


WRITER = textwrap.dedent(
    """
    import sys
    import numpy as np
    from foundation.runfile import RunWriter
    root, swmr = sys.argv[1], sys.argv[2] == "1"
    with RunWriter(root + "/calibration.h5", "calibration", view_angle_deg=10.0) as run:
        run.create_frames(16, 16, 12)
        run.append_frames(np.ones((5, 16, 16)))
    run = RunWriter(root + "/forced.h5", "forced", view_angle_deg=10.0, swmr=swmr)
    run.create_frames(64, 64, 12)
    run.begin_streaming()
    i = 0
    while True:
        run.append_frames(np.full((4, 64, 64), i % 4096))
        i += 1
        if i == 20:
            print("ready", flush=True)
    """
)


@pytest.mark.parametrize("swmr", [False, True])
def test_sigkill_while_writing_leaves_earlier_runs_intact_and_current_partial(tmp_path, swmr):
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(tmp_path), "1" if swmr else "0"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    try:
        assert proc.stdout.readline().strip() == b"ready"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    complete = inspect_run(tmp_path / "calibration.h5")
    assert complete.complete
    with open_run(tmp_path / "calibration.h5") as f:
        assert f["camera/frames"].shape == (5, 16, 16)
    assert not (tmp_path / "forced.h5").exists()
    info = inspect_run(partial_path(tmp_path / "forced.h5"))
    assert info.status == "partial"
    assert info.readable, info.error  # flushed after every chunk, so HDF5 can still open it
    with open_run(partial_path(tmp_path / "forced.h5"), allow_partial=True) as f:
        assert f["camera/frames"].shape[0] >= 80  # the frames flushed before "ready" are there


def test_campaign_layout(tmp_path):
    layout = CampaignLayout(tmp_path)
    assert view_dir_name(-30) == "view_-030.0" and view_dir_name(0) == "view_+000.0"
    assert view_dir_name(70.0) == "view_+070.0"
    assert layout.run_path(-30.0, "forced") == tmp_path / "view_-030.0" / "forced.h5"
    assert layout.run_state(-30.0, "forced") == "missing"
    _write_complete(layout.run_path(-30.0, "unforced"))
    RunWriter(layout.run_path(-30.0, "forced"), "forced").abort("Ctrl-C")
    with RunWriter(layout.run_path(10.0, "dark"), "dark"):
        pass
    assert layout.view_angles_deg() == [-30.0, 10.0]
    assert layout.runs(-30.0) == {"forced": "aborted", "unforced": "complete"}
    assert layout.run_state(10.0, "dark") == "complete"
    assert set(RUN_KINDS) >= set(layout.runs(-30.0))
    with pytest.raises(ValueError, match="run kind"):
        layout.run_path(0.0, "hot")


def test_an_emergency_stop_thread_closing_the_run_never_races_the_writer(tmp_path):
    import threading

    writer = RunWriter(tmp_path / "forced.h5", "forced", view_angle_deg=0.0)
    writer.create_growing("daq/pressure_v", (4,), np.float64, "V")
    stop = threading.Event()
    errors: list[BaseException] = []

    def write() -> None:
        try:
            while not stop.is_set():
                writer.append("daq/pressure_v", np.ones((64, 4)))
                writer.log_event("chunk")
        except BaseException as exc:  # noqa: BLE001 - the test inspects what the writer raised
            errors.append(exc)

    thread = threading.Thread(target=write)
    thread.start()
    threading.Event().wait(0.2)
    writer.abort("emergency stop: interlock pressure")  # from this thread, while the other writes
    thread.join(5)
    stop.set()
    assert len(errors) == 1 and isinstance(errors[0], RunFileError)
    assert "closed as aborted: emergency stop: interlock pressure" in str(errors[0])
    info = inspect_run(tmp_path / "forced.h5.partial")
    assert info.status == "aborted" and info.readable
    with h5py.File(tmp_path / "forced.h5.partial", "r") as f:
        assert f["daq/pressure_v"].shape[0] % 64 == 0 and f["daq/pressure_v"].shape[0] > 0
