"""Data integrity: checksums written at close and verified by ``campaign status --verify``, by a resume and
by ``ctc process``; damaged and corrupt files set aside (never deleted) before a run is recorded again;
the plan's files checked before any device; the disk pre-flight and a disk filling mid-run; ``ctc
process`` refusing garbage."""

from __future__ import annotations

import json
import resource
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest
from pipeline_setup import write_forced
from sequencer_support import fast_rig, sim_bench, write_plan

from acquisition import disk
from acquisition.disk import DiskSpaceError
from acquisition.plan import load_plan
from acquisition.sequencer import Acquisition
from ctc.cli.main import main
from foundation.checksums import verify_checksums
from foundation.layout import CampaignLayout
from foundation.runfile import RunWriter, inspect_run, partial_path
from reconstruction.pipeline.config import ProcessConfig, ViewsSection
from reconstruction.pipeline.errors import PipelineError
from reconstruction.pipeline.inputs import Skip, discover_views
from reconstruction.pipeline.process import check_usable_views


def _calibration(path):
    with RunWriter(path, "calibration", view_angle_deg=0.0) as run:
        run.create_frames(4, 4, 12)
        run.append_frames(np.full((2, 4, 4), 100, np.uint16))


def _forced(layout, angle):
    path = write_forced(layout.run_path(angle, "forced"))
    _calibration(layout.run_path(angle, "calibration"))
    return path


def test_every_dataset_is_checksummed_at_close_and_each_kind_of_damage_is_found(tmp_path):
    paths = [write_forced(tmp_path / f"forced{k}.h5") for k in range(3)]
    assert all(verify_checksums(p) == [] for p in paths)
    with h5py.File(paths[0], "r+") as f:
        f["camera/frames"][3, 1, 1] = 4000  # bytes overwritten in place
    with h5py.File(paths[1], "r+") as f:
        del f["daq/pressure_pa"]
    with h5py.File(paths[2], "r+") as f:
        del f["camera/frames"]
        f["camera/frames"] = "frames"  # replaced by a string
    assert verify_checksums(paths[0]) == ["/camera/frames: contents changed since the run was closed"]
    assert verify_checksums(paths[1]) == ["/daq/pressure_pa: missing"]
    assert verify_checksums(paths[2]) == ["/camera/frames: contents changed since the run was closed"]


def test_campaign_status_verify_reports_corrupt_and_invalid_runs(tmp_path, capsys):
    plan = write_plan(tmp_path, [0.0, 30.0])
    layout = CampaignLayout(tmp_path)
    _forced(layout, 0.0)
    with h5py.File(layout.run_path(0.0, "forced"), "r+") as f:
        f["camera/frames"][0, 0, 0] = 7
    writer = RunWriter(layout.run_path(30.0, "calibration"), "calibration", view_angle_deg=30.0)
    writer.invalid(["calibration plate not seen: 0 dots found in the mean image, at least 10 needed"])
    assert main(["campaign", "status", "--config", str(plan)]) == 0
    plain = capsys.readouterr().out
    assert "corrupt" not in plain and "invalid" in plain  # without --verify a complete file is trusted
    assert main(["campaign", "status", "--config", str(plan), "--verify", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["views"][0]["runs"]["forced"] == "corrupt"
    assert out["views"][1]["runs"]["calibration"] == "invalid"
    assert out["problems"] == [
        "view +0.0 forced: corrupt: /camera/frames: contents changed since the run was closed",
        "view +30.0 calibration: invalid: calibration plate not seen: 0 dots found in the mean image, at least "
        "10 needed",
    ]
    assert {"angle_deg": 0.0, "kind": "forced"} in out["pending"]


def test_a_resume_records_a_corrupt_run_again(tmp_path):
    plan = load_plan(write_plan(tmp_path, [0.0]))
    layout = CampaignLayout(tmp_path)
    _forced(layout, 0.0)
    acquisition = Acquisition(plan, tmp_path, fast_rig(), None, None, None)  # no device is needed to plan
    assert "forced" not in acquisition.todo(plan.views[0])
    with h5py.File(layout.run_path(0.0, "forced"), "r+") as f:
        f["daq/exposure_v"][5] = 1.0
    assert "forced" in acquisition.todo(plan.views[0])


def test_the_disk_pre_flight_refuses_with_the_numbers_before_anything_is_touched(tmp_path, monkeypatch):
    plan = load_plan(write_plan(tmp_path, [0.0]))
    acquisition = Acquisition(plan, tmp_path, fast_rig(), None, None, None)  # devices never reached

    class Usage:
        free = 20 * 10**6

    monkeypatch.setattr(disk.shutil, "disk_usage", lambda folder: Usage)
    with pytest.raises(
        DiskSpaceError, match=r"view \+0.0's 3 runs need 83 MB of disk in .* it has 20 MB free"
    ):
        acquisition.run_view(plan.views[0])
    assert acquisition.session is None


def test_a_missing_forcing_setting_is_refused_before_any_device(tmp_path, capsys):
    plan = write_plan(tmp_path, [0.0], "\n".join(["", "[calibration.plate]", "dot_diameter_mm = 12.0"]))
    plan.write_text(
        plan.read_text().replace("frame_rate_hz = 10000", 'frame_rate_hz = 10000\nsetting = "none.toml"')
    )
    code = main(
        ["acquire", "--config", str(plan), "--sim", "--yes", "--view-angle-deg", "0", "--no-progress"]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "forced.setting = 'none.toml': cannot read forcing setting" in err
    assert "calibration.plate.dot_diameter_mm = 12: the dots would touch" in err
    assert not (tmp_path / "campaign.log").exists()  # nothing was started


def test_a_damaged_run_is_set_aside_and_recorded_again_before_the_flame_is_lit(tmp_path):
    plan_path = write_plan(tmp_path, [0.0])
    plan_path.write_text(
        plan_path.read_text().replace("{angle_deg = 0.0}", '{angle_deg = 0.0, runs = ["unforced"]}')
    )
    plan = load_plan(plan_path)
    layout = CampaignLayout(tmp_path)
    with sim_bench() as bench:
        assert bench.acquisition(plan, tmp_path).run_view(plan.views[0]).runs == {"unforced": "complete"}
        final = layout.run_path(0.0, "unforced")
        size = final.stat().st_size
        with open(final, "r+b") as f:
            f.truncate(size // 2)  # damaged at its final name
        assert layout.run_state(0.0, "unforced") == "partial"
        seen = []

        def hook(step):
            if step == "air on":
                seen.append(sorted(p.name for p in final.parent.iterdir()))

        result = bench.acquisition(plan, tmp_path, on_step=hook).run_view(plan.views[0])
    assert result.runs == {"unforced": "complete"}
    aside = [p for p in final.parent.iterdir() if p.name.startswith("unforced.damaged-")]
    assert len(aside) == 1 and aside[0].stat().st_size == size // 2  # kept as it was, never deleted
    assert seen and seen[0] == [aside[0].name]  # set aside before the air (and then the fuel) came on
    assert verify_checksums(final) == []


def test_process_skips_invalid_corrupt_and_flameless_views_with_the_reason(tmp_path):
    layout = CampaignLayout(tmp_path)
    for angle in (-30.0, 0.0, 30.0, 60.0):
        _forced(layout, angle)
    with h5py.File(layout.run_path(0.0, "forced"), "r+") as f:
        f["daq/exposure_v"][0] = 3.0
    final = layout.run_path(30.0, "calibration")
    final.unlink()
    RunWriter(final, "calibration", view_angle_deg=30.0).invalid(["calibration plate not seen: 0 dots found"])
    flameless = layout.run_path(60.0, "forced")
    flameless.unlink()
    with RunWriter(flameless, "forced", view_angle_deg=60.0) as run:
        run.create_frames(4, 4, 12)
        run.append_frames(np.zeros((5, 4, 4), np.uint16))
        run.file.create_group("validity").attrs["flameless_frames"] = 5
    usable, skips = discover_views(tmp_path, ViewsSection())
    assert [v.angle_deg for v in usable] == [-30.0]
    reasons = {s.angle_deg: s.reason for s in skips}
    assert reasons[0.0] == "forced run is corrupt: /daq/exposure_v: contents changed since the run was closed"
    assert reasons[30.0].startswith(
        "no calibration images (calibration run is invalid: calibration plate not seen"
    )
    assert reasons[60.0] == "forced run is flameless: 5 of 5 frames carry no flame signal"


def test_process_refuses_too_few_views_or_too_narrow_an_arc_naming_them():
    skipped = [Skip(0.0, "forced run is corrupt: /camera/frames: contents changed since the run was closed")]
    config = ProcessConfig()
    assert check_usable_views([-60.0, 0.0, 60.0], [], config) == 120.0
    with pytest.raises(
        PipelineError, match=r"span 20 deg, views.min_arc_deg = 60: \+0.0 deg: forced run is corrupt"
    ):
        check_usable_views([-30.0, -10.0], skipped, config)
    with pytest.raises(
        PipelineError, match=r"1 usable views, views.min_views = 2: \+0.0 deg: forced run is corrupt"
    ):
        check_usable_views([30.0], skipped, config)


FULL_PLAN = """name = "full"
views = [{angle_deg = 0.0, runs = ["unforced"]}]
[camera]
resolution = [256, 256]
[unforced]
frames = 200
frame_rate_hz = 100
"""


def _file_size_limit(limit_bytes: int):
    def apply() -> None:  # in the child: writes past the limit fail with EFBIG, as on a full disk
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return apply


def test_running_out_of_disk_mid_run_aborts_it_after_the_fuel_first_stop(tmp_path):
    """26 MB of frames for at most 8 MB per file: the download stops before HDF5 fails (no traceback
    spam, no SIGSEGV), the emergency stop cuts the fuel first, the run is closed aborted with the reason."""
    plan = tmp_path / "campaign.toml"
    plan.write_text(FULL_PLAN, encoding="utf-8")
    cmd = [sys.executable, "-m", "ctc", "acquire", "--config", str(plan), "--sim", "--yes", "--view-angle-deg", "0",
           "--no-progress"]  # fmt: skip
    done = subprocess.run(
        cmd, preexec_fn=_file_size_limit(8_000_000), capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 2, done.stderr[-2000:]
    assert done.stderr.strip().splitlines()[-1].startswith("ctc: error: disk full: ")
    assert "Traceback" not in done.stderr
    info = inspect_run(partial_path(CampaignLayout(tmp_path).run_path(0.0, "unforced")))
    assert info.status == "aborted" and "DiskFullError: disk full" in info.attrs["abort_reason"]
    log = (tmp_path / "campaign.log").read_text()
    assert log.index("emergency stop: fuel solenoid closed") < log.index("at purge")
