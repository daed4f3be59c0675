"""Campaign plans: defaults, refusals naming the key, checks against the rig, status and resume."""

from __future__ import annotations

import json

import pytest

from acquisition.plan import CampaignPlan, check_plan_against_rig, load_plan, resolve_rig_path
from acquisition.status import campaign_status, pending_runs
from ctc.cli.main import main
from foundation.errors import ConfigError
from foundation.layout import CampaignLayout
from foundation.runfile import RunWriter

PLAN = """
name = "test"
rig = "rig.toml"
views = [{angle_deg = -30}, {angle_deg = 0}, {angle_deg = 30, runs = ["calibration", "unforced"]}]
"""


def _plan(tmp_path, text=PLAN):
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return path


def test_defaults_are_the_thesis_values(tmp_path):
    plan = load_plan(_plan(tmp_path))
    assert plan.calibration.images == 50
    assert (plan.unforced.frames, plan.unforced.frame_rate_hz) == (1000, 100.0)
    assert (plan.forced.frames, plan.forced.frame_rate_hz, plan.forced.pressure_sample_rate_hz) == (
        20000,
        10000.0,
        51200.0,
    )
    assert plan.runs_of(plan.views[0]) == ["calibration", "unforced", "forced"]
    assert plan.runs_of(plan.views[2]) == ["calibration", "unforced"]
    assert resolve_rig_path(plan, tmp_path / "campaign.toml") == tmp_path / "rig.toml"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (PLAN + "\n[unforced]\nframz = 3\n", "unknown key 'unforced.framz'"),
        (PLAN + "\n[unforced]\nframes = -5\n", "unforced.frames = -5: Input should be greater than 0"),
        (PLAN + "\n[forced]\npressure_channels = []\n", "forced: a forced run needs pressure_channels"),
        ("views = []\n", "views = []: List should have at least 1 item"),
        ("views = [{angle_deg = 10}, {angle_deg = 10.0}]\n", "views repeat an angle"),
    ],
)
def test_bad_plans_are_refused_naming_the_key(tmp_path, text, expected):
    with pytest.raises(ConfigError) as info:
        load_plan(_plan(tmp_path, text))
    assert expected in str(info.value)
    assert str(info.value).startswith(str(tmp_path / "campaign.toml"))


def test_plan_is_checked_against_the_rig(sim_rig):
    plan = CampaignPlan.model_validate(
        {
            "views": [{"angle_deg": -80}, {"angle_deg": 0}],
            "camera": {"resolution": [640, 480], "bit_depth": 16},
            "forced": {"frame_rate_hz": 12345, "pressure_channels": ["P1", "P9"], "frames": 50000},
        }
    )
    with pytest.raises(ConfigError) as info:
        check_plan_against_rig(plan, sim_rig, "c.toml")
    lines = str(info.value).splitlines()
    assert "c.toml: views[0].angle_deg = -80.0: outside the hinge range -70.0..70.0 deg" in lines
    assert any(line.startswith("c.toml: camera.resolution = 640x480: the camera offers") for line in lines)
    assert any("camera.bit_depth = 16" in line for line in lines)
    assert any(line.startswith("c.toml: forced.frame_rate_hz = 12345") for line in lines)
    assert any("forced.frames = 50000" in line for line in lines)
    assert any("forced.pressure_channels = ['P9']" in line for line in lines)
    check_plan_against_rig(CampaignPlan.model_validate({"views": [{"angle_deg": 70}]}), sim_rig)


def test_status_and_resume_order(tmp_path, capsys):
    path = _plan(tmp_path)
    plan = load_plan(path)
    layout = CampaignLayout(tmp_path)
    with RunWriter(layout.run_path(-30, "calibration"), "calibration", view_angle_deg=-30):
        pass
    RunWriter(layout.run_path(-30, "unforced"), "unforced", view_angle_deg=-30).abort("Ctrl-C")
    status = campaign_status(plan, tmp_path)
    assert status[0].runs == {"calibration": "complete", "unforced": "aborted", "forced": "missing"}
    assert pending_runs(status)[:2] == [(-30.0, "unforced"), (-30.0, "forced")]
    assert len(pending_runs(status)) == 7
    assert main(["campaign", "status", "--config", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["views"][0]["runs"]["unforced"] == "aborted" and len(out["pending"]) == 7
    assert main(["campaign", "status", "--config", str(path)]) == 0
    assert "0 of 3 views complete; 7 runs to record" in capsys.readouterr().out


def test_a_campaign_level_flat_is_pending_once_and_done_for_every_view(tmp_path):
    plan = load_plan(_plan(tmp_path, PLAN + "\n[flat]\nenabled = true\n"))
    status = campaign_status(plan, tmp_path)
    assert [v.runs.get("flat") for v in status] == ["missing", "missing", None]  # view 3 lists its runs
    flats = [entry for entry in pending_runs(status) if entry[1] == "flat"]
    assert flats == [(-30.0, "flat")]
    with RunWriter(CampaignLayout(tmp_path).run_path(None, "flat"), "flat"):
        pass
    status = campaign_status(plan, tmp_path)
    assert [v.runs.get("flat") for v in status] == ["complete", "complete", None]
    assert not [entry for entry in pending_runs(status) if entry[1] == "flat"]


@pytest.mark.parametrize("amplitude_pa", [1e9, 1000.5])
def test_pressure_target_above_the_interlock_limit_is_refused(sim_rig, amplitude_pa):
    assert sim_rig.safety.max_pressure_amplitude_pa == 1000.0
    plan = CampaignPlan.model_validate(
        {"views": [{"angle_deg": 0}], "forced": {"amplitude_pa": amplitude_pa}}
    )
    with pytest.raises(ConfigError) as info:
        check_plan_against_rig(plan, sim_rig, "c.toml")
    assert f"c.toml: forced.amplitude_pa = {amplitude_pa:g}: allowed 0..1000 Pa" in str(info.value)
    plan = CampaignPlan.model_validate({"views": [{"angle_deg": 0}], "forced": {"amplitude_pa": 1000.0}})
    check_plan_against_rig(plan, sim_rig)


def test_an_infinite_pressure_target_is_refused_when_the_plan_is_read(tmp_path):
    with pytest.raises(ConfigError, match="forced.amplitude_pa = inf: Input should be a finite number"):
        load_plan(_plan(tmp_path, "views = [{angle_deg = 0.0}]\n[forced]\namplitude_pa = inf\n"))
