"""``ctc demo --smoke``: a whole simulated campaign recorded, processed, scored and reported."""

from __future__ import annotations

import re
from dataclasses import replace

import pytest

from ctc.cli.main import main
from ctc.demo.preset import PRESETS
from ctc.demo.run import DemoDiskError, check_disk


def test_smoke_demo_writes_the_report(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--smoke", "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    report = out / "report.md"
    assert f"report: {report.resolve()}" in printed
    text = report.read_text()
    for heading in ("## Summary", "## Forcing tuning", "## Calibration residuals per view",
                    "## Frames per phase bin", "## Reconstruction quality against the simulator's true flame",
                    "## Figures"):  # fmt: skip
        assert heading in text
    preset = PRESETS["smoke"]
    # every view calibrated, used, and its forced run measured at the target spin ratio
    assert f"| views used | {len(preset.views_deg)} of {len(preset.views_deg)}" in text
    assert "(within 0.05 of the target)" in text
    assert len(re.findall(r"^\| [+-]\d+ \| \d+ \| 0\.\d{3} \| \d+\.\d{3} \|$", text, flags=re.M)) == len(
        preset.views_deg
    )
    # the phase volumes resemble the simulator's true flame of the frames in their bins
    q = [float(v) for v in re.findall(r"^\| phase \d+ deg \| (\d\.\d{3}) \|$", text, flags=re.M)]
    assert len(q) == preset.phases and min(q) >= 0.8
    frames = re.search(r"^\| all \| (.*) \|$", text, flags=re.M).group(1).split(" | ")
    assert sum(int(n) for n in frames) > 0.8 * len(preset.views_deg) * preset.forced_frames
    for image in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (out / image).is_file(), image
    assert (out / "campaign" / "view_+000.0" / "forced.h5").is_file()
    # run again into the same folder: one line, before anything is recorded
    assert main(["demo", "--smoke", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"ctc: error: --out {str(out)!r} is not empty")


def test_a_demo_into_a_folder_that_holds_something_is_refused(tmp_path, capsys):
    (tmp_path / "report.md").write_text("an earlier demo")
    assert main(["demo", "--smoke", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "is not empty" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]


def test_full_demo_checks_the_disk_first(tmp_path):
    full = PRESETS["full"]
    assert full.disk_needed_gb == 160.0 and len(full.views_deg) == 15 and full.forced_frames == 20000
    impossible = replace(full, disk_needed_gb=1e9)
    with pytest.raises(
        DemoDiskError, match=r"the full demo needs about 1000000000 GB of free disk in .*; it has"
    ):
        check_disk(impossible, tmp_path / "new" / "demo")
    assert not (tmp_path / "new").exists()  # the refusal leaves no empty folder
    check_disk(replace(full, disk_needed_gb=0.001), tmp_path)
