"""``ctc acquire`` and ``ctc campaign run``: bad plans refused before any device is touched, ``--yes``
refused on a real rig, one view recorded, resume skips complete runs, ``--overwrite`` redoes them."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sequencer_support import PLAN_TOML, fast_rig, rig_toml, sim_bench, wait_until, write_plan

from acquisition.forcing_setting import load_setting
from ctc.cli.main import main
from foundation.config import default_sim_rig
from foundation.config.writer import dump_toml
from foundation.layout import CampaignLayout
from foundation.runfile import inspect_run, open_run

BUS = "alicat:sim://alicat"
GOOD = PLAN_TOML.format(views="{angle_deg = -30.0}")


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """A running simulated rig and a rig file pointing at its live endpoints."""
    with sim_bench(fast_rig()) as bench:
        path = tmp_path_factory.mktemp("rig") / "live.toml"
        path.write_text(rig_toml(bench.rig), encoding="utf-8")
        yield bench, path


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda t: t.replace("frames = 10\n", "framez = 10\n"), "unknown key 'unforced.framez'"),
        (lambda t: t.replace("frames = 10\n", "frames = -10\n"), "unforced.frames = -10"),
        (
            lambda t: t.replace("angle_deg = -30.0", "angle_deg = -80.0"),
            "views[0].angle_deg = -80.0: outside the hinge",
        ),
        (
            lambda t: t.replace("frame_rate_hz = 100\n", "frame_rate_hz = 123\n"),
            "unforced.frame_rate_hz = 123",
        ),
        (lambda t: t + "pressure_channels = []\n", "forced: a forced run needs pressure_channels"),
        (lambda t: t + "[flow]\nphi = 1.6\n", "flow (velocity_m_s = 18, phi = 1.6): equivalence ratio"),
        (
            lambda t: t.replace("frames = 100\n", "frames = 21000\nframe_rate_hz = 100\n", 1).replace(
                "frame_rate_hz = 10000\n", ""
            ),
            "forced.frames = 21000: 210 s at 100 Hz is longer than the hot-run",
        ),
    ],
    ids=[
        "unknown-key",
        "negative-frames",
        "angle-outside-hinge",
        "frame-rate",
        "forced-without-pressure",
        "phi-outside-band",
        "hot-run-too-long",
    ],
)
def test_bad_plans_are_refused_before_any_device_is_touched(live, tmp_path, capsys, edit, expected):
    bench, rig = live
    plan = tmp_path / "campaign.toml"
    plan.write_text(edit(GOOD), encoding="utf-8")
    sent = len(bench.device(BUS).commands)
    code = main(["acquire", "--config", str(plan), "--rig", str(rig), "--yes", "--view-angle-deg", "-30"])
    assert code == 2
    assert expected in capsys.readouterr().err
    assert len(bench.device(BUS).commands) == sent  # not one byte to the MFCs
    assert bench.device("camera").status() == "LIVE" and bench.device("daq").status()["configured"] is None
    assert not CampaignLayout(tmp_path).view_dir(-30.0).exists()


def test_yes_is_refused_on_a_real_rig(tmp_path, capsys):
    data = default_sim_rig().model_dump(mode="json", exclude_none=True)
    del data["sim"]
    rig = tmp_path / "real.toml"
    rig.write_text(dump_toml(data), encoding="utf-8")
    plan = write_plan(tmp_path, [-30.0])
    assert main(["campaign", "run", "--config", str(plan), "--rig", str(rig), "--yes"]) == 2
    assert "--yes is refused on a real rig" in capsys.readouterr().err


def test_one_view_then_resume_then_overwrite(live, tmp_path, capsys):
    bench, rig = live
    plan = write_plan(tmp_path, [-30.0, 0.0])
    argv = [
        "acquire",
        "--config",
        str(plan),
        "--rig",
        str(rig),
        "--yes",
        "--no-progress",
        "--view-angle-deg",
        "-30",
    ]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs"] == {"calibration": "complete", "unforced": "complete", "forced": "complete"}
    layout = CampaignLayout(tmp_path)
    forced = layout.run_path(-30.0, "forced")
    stamp = forced.stat().st_mtime_ns
    log = layout.log_path.read_text()
    for line in (
        "step: fuel on",
        "mfc.fuel.set_flow_slpm(",
        "camera.configure(",
        "daq.pulse(",
        "fgen.set_channel(",
    ):
        assert line in log
    assert main(argv) == 0  # resume: nothing left to record
    assert json.loads(capsys.readouterr().out)["skipped"] == ["calibration", "unforced", "forced"]
    assert forced.stat().st_mtime_ns == stamp
    assert main([*argv, "--overwrite"]) == 0
    capsys.readouterr()
    assert forced.stat().st_mtime_ns != stamp
    assert main(["campaign", "status", "--config", str(plan), "--json"]) == 0
    status = json.loads(capsys.readouterr().out)
    assert status["views"][0]["runs"]["forced"] == "complete"
    assert status["pending"] == [{"angle_deg": 0.0, "kind": k} for k in ("calibration", "unforced", "forced")]
    wait_until(bench, lambda: bench.model.air_slpm() < 1.0 and not bench.model.solenoid_open(),
               bench.watchdog_s + 1.0)  # shut down  # fmt: skip


def test_console_prompts_have_a_default_and_a_way_to_abort():
    import io

    from acquisition.prompts import ConsolePrompter, PromptAborted

    out = io.StringIO()
    prompter = ConsolePrompter(io.StringIO("\nn\nmaybe\ny\na\n"), out)
    assert prompter.ask("insert the calibration plate") is True  # Enter: the default
    assert prompter.ask("confirm the flame is lit") is False
    assert prompter.ask("remove the plate", default=False) is True  # 'maybe' is asked again
    assert "answer y (yes), n (no) or a (abort)" in out.getvalue()
    with pytest.raises(PromptAborted, match="aborted by the operator"):
        prompter.ask("cap the lens")
    with pytest.raises(PromptAborted, match="end of input"):
        prompter.ask("uncap the lens")
    assert ">>> insert the calibration plate [Y/n/a=abort]" in out.getvalue()


def test_the_plan_names_its_rig(tmp_path, capsys):
    data = default_sim_rig().model_dump(mode="json", exclude_none=True)
    del data["sim"]
    (tmp_path / "rigs").mkdir()
    (tmp_path / "rigs" / "lab.toml").write_text(dump_toml(data), encoding="utf-8")
    plan = write_plan(tmp_path, [-30.0])
    plan.write_text('rig = "rigs/lab.toml"\n' + plan.read_text(), encoding="utf-8")
    assert main(["acquire", "--config", str(plan), "--yes", "--view-angle-deg", "-30"]) == 2
    assert "--yes is refused on a real rig" in capsys.readouterr().err  # the plan's rig was the one loaded
    plan.write_text(plan.read_text().replace('rig = "rigs/lab.toml"\n', ""), encoding="utf-8")
    assert main(["acquire", "--config", str(plan), "--yes", "--view-angle-deg", "-30"]) == 2
    assert "the plan names no rig" in capsys.readouterr().err


def test_campaign_run_end_to_end_on_the_in_process_simulated_rig(tmp_path, capsys):
    """``ctc campaign run --yes`` with a plan naming a simulated rig file (``sim://`` endpoints: the
    command starts the simulator itself, as ``--sim`` does; the file only shortens the cool-down)."""
    (tmp_path / "rig.toml").write_text(rig_toml(fast_rig()), encoding="utf-8")
    plan = write_plan(tmp_path, [-30.0, 30.0])
    plan.write_text('rig = "rig.toml"\n' + plan.read_text(), encoding="utf-8")
    assert main(["campaign", "run", "--config", str(plan), "--yes", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [v["angle_deg"] for v in out["views"]] == [-30.0, 30.0]
    assert all(set(v["runs"].values()) == {"complete"} for v in out["views"])
    assert main(["campaign", "status", "--config", str(plan), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["pending"] == []
    layout = CampaignLayout(tmp_path)
    for angle in (-30.0, 30.0):
        with open_run(layout.run_path(angle, "forced")) as f:
            assert f.attrs["view_angle_deg"] == angle and f["camera/frames"].shape == (100, 256, 256)
            assert f["daq/pressure_pa"].shape[1] == 3 and f["camera"].attrs["dropped_frames"] == 0
            assert f["forcing"].attrs["condition"] == "hot"
        assert inspect_run(layout.tuning_dir / f"hot_view_{angle:+06.1f}.h5").status == "complete"
        assert load_setting(layout.tuning_dir / f"setting_view_{angle:+06.1f}.toml").condition == "hot"
    log = layout.log_path.read_text()
    assert log.count("step: view ") == 2 and log.count("shutdown complete") == 2
    # --yes hands the prompts to the simulated operator: the plate was inserted for the calibration
    # runs (bright dots on a dark plate) and the camera moved to each view angle (the images differ)
    plates = []
    for angle in (-30.0, 30.0):
        with open_run(layout.run_path(angle, "calibration")) as f:
            mean = f["camera/frames"][...].mean(axis=0)
        assert np.percentile(mean, 99) > 4 * max(np.median(mean), 1.0)
        plates.append(mean)
    assert not np.allclose(plates[0], plates[1], rtol=0.05, atol=5.0)
