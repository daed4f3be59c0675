"""The ``ctc`` command line: one JSON object out, one line per error, never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from ctc.cli.main import main

REPO = Path(__file__).resolve().parents[1]


def run_ctc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ctc", *args], cwd=REPO, capture_output=True, text=True, timeout=60
    )


def test_bad_rig_file_is_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[burners]\ntube_diameter_mm = -18\n")
    result = run_ctc("rig", "check", "--rig", str(bad))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert (
        result.stderr.strip()
        == f"ctc: error: {bad}: burners.tube_diameter_mm = -18: Input should be greater than 0"
    )
    assert result.stdout == ""


def test_missing_rig_file_is_one_line(tmp_path):
    result = run_ctc("selfcheck", "--rig", str(tmp_path / "none.toml"))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "cannot read rig config" in result.stderr


def test_selfcheck_on_the_simulated_rig_prints_one_json_object(capsys):
    assert main(["selfcheck", "--sim"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is True and out["simulated"] is True
    assert {c["name"] for c in out["checks"]} >= {"rig config", "clock", "run files"}


def test_rig_check_and_show(capsys, tmp_path):
    assert main(["rig", "show"]) == 0
    template = capsys.readouterr().out
    assert "[mfc.fuel]" in template
    path = tmp_path / "rig.toml"
    path.write_text(template)
    assert main(["rig", "check", "--rig", str(path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mfc"]["fuel"]["gas"] == "C2H4" and out["sensors"] == ["P1", "P2", "P3"]


def test_rig_commands_need_a_rig(capsys):
    assert main(["selfcheck"]) == 2
    assert "one of the arguments --rig --sim is required" in capsys.readouterr().err
