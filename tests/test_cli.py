"""The ``ctc`` command line: one JSON object out, one line per error, never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from ctc.cli.main import main
from foundation.config import default_sim_rig_path

REPO = Path(__file__).resolve().parents[1]


def run_ctc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ctc", *args], cwd=REPO, capture_output=True, text=True, timeout=60
    )


def test_bad_rig_file_is_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        default_sim_rig_path().read_text().replace("tube_diameter_mm = 18.0", "tube_diameter_mm = -18")
    )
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
    ceilings = {c["key"]: c for c in out["ceilings"]}
    assert (
        ceilings["safety.ignition_timeout_s"]["ceiling"] == 5.0
        and "HAZOP" in ceilings["safety.ignition_timeout_s"]["reason"]
    )
    assert ceilings["safety.purge_air_slpm"] == {
        "key": "safety.purge_air_slpm",
        "value": 100.0,
        "ceiling": 600.0,
        "reason": "device rating: the air MFCs' full scales together (mfc.*.full_scale_slpm)",
    }
    assert ceilings["fgen.limits.max_amplitude_vpp"]["ceiling"] == 2.0
    assert all(c["value"] <= c["ceiling"] for c in out["ceilings"])


def test_rig_check_prints_the_flame_monitor_and_its_ceilings(capsys, tmp_path):
    assert main(["rig", "show"]) == 0
    template = capsys.readouterr().out
    path = tmp_path / "rig.toml"
    flame = '\n[flame_monitor]\nbackend = "daq"\nchannel = "ai7"\nthreshold_v = 1.5\npolarity = "low"\nsamples = 32\n'
    path.write_text(template + flame)
    assert main(["rig", "check", "--rig", str(path)]) == 0
    out = json.loads(capsys.readouterr().out)
    monitor = out["flame_monitor"]
    assert monitor["backend"] == "daq" and monitor["configured"] == "daq"
    assert monitor["settings"]["channel"] == "ai7" and monitor["settings"]["threshold_v"] == 1.5
    assert monitor["settings"]["polarity"] == "low" and monitor["settings"]["samples"] == 32
    ceilings = {c["key"]: c for c in out["ceilings"]}
    assert (
        ceilings["flame_monitor.samples"]["value"] == 32
        and ceilings["flame_monitor.samples"]["ceiling"] == 82
    )
    assert ceilings["flame_monitor.threshold_v"]["ceiling"] == 5.0
    assert {"flame_monitor.noise_threshold_pa", "flame_monitor.max_age_s"} <= set(ceilings)
    # a reading longer than half the interlock period is refused, naming the key and its ceiling
    path.write_text(template + flame.replace("samples = 32", "samples = 1000"))
    assert main(["rig", "check", "--rig", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "flame_monitor.samples = 1000: above its ceiling 82" in err and len(err.splitlines()) == 1


def test_rig_commands_need_a_rig(capsys):
    assert main(["selfcheck"]) == 2
    assert "one of the arguments --rig --sim is required" in capsys.readouterr().err


def test_sim_serve_refuses_two_units_with_one_address_in_one_line(tmp_path, capsys):
    rig = tmp_path / "dup.toml"
    rig.write_text(default_sim_rig_path().read_text().replace('unit_id = "B"', 'unit_id = "A"'))
    code = main(["sim", "serve", "--rig", str(rig), "--write-rig", str(tmp_path / "live.toml")])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "the same unit_id 'A' on the bus 'sim://alicat'" in lines[0]
    assert not (tmp_path / "live.toml").exists()
