"""The sequencer's dark, background and flat runs on the simulated camera, with and without its defects."""

from __future__ import annotations

import numpy as np
import pytest
from sequencer_support import PLAN_TOML, fast_rig, sim_bench

from acquisition.plan import check_plan_against_rig, load_plan
from foundation.config import RigConfig
from foundation.config.loader import validate
from foundation.errors import ConfigError
from foundation.layout import CampaignLayout
from foundation.runfile import open_run
from reconstruction.preprocess import PreprocessConfig, view_inputs
from sim.operator import SimulatedOperator

COLD = """
[dark]
enabled = true
frames = 16
[background]
enabled = true
frames = 16
[flat]
enabled = true
frames_per_level = 32
"""
GATES_S = [1 / 20000, 1 / 10000, 1 / 5000, 1 / 3000, 1 / 2000, 1 / 1000]


def defect_rig(defects: bool) -> RigConfig:
    data = fast_rig().model_dump(mode="json", exclude_none=True)
    data["sim"]["camera_defects"] = defects
    return validate(RigConfig, data, "<test rig>")


def record_cold_view(tmp_path, defects: bool):
    """One view's dark, background and flat runs through the simulated operator; returns its prompts."""
    text = PLAN_TOML.format(views='{angle_deg = 10.0, runs = ["dark", "background", "flat"]}') + COLD
    (tmp_path / "campaign.toml").write_text(text, encoding="utf-8")
    plan = load_plan(tmp_path / "campaign.toml")
    with sim_bench(defect_rig(defects)) as bench:
        check_plan_against_rig(plan, bench.rig)
        operator = SimulatedOperator.connect(bench.rig.sim.link)
        try:
            result = bench.acquisition(plan, tmp_path, prompter=operator).run_view(plan.views[0])
        finally:
            operator.close()
        truth = bench.device("sensor").camera((256, 256)) if defects else None
    assert result.runs == {"dark": "complete", "background": "complete", "flat": "complete"}
    assert (
        bench.acquisition(plan, tmp_path).todo(plan.views[0]) == []
    )  # the campaign's flat counts for the view
    return operator.asked, truth


@pytest.fixture(scope="module")
def with_defects(tmp_path_factory):
    folder = tmp_path_factory.mktemp("defects")
    return folder, *record_cold_view(folder, defects=True)


def test_flat_run_steps_the_gate_and_records_each_frames_level(with_defects):
    folder, asked, _ = with_defects
    assert asked == [
        "move the camera to 10 deg and lock the hinge",
        "cap the lens",
        "uncap the lens",
        "place the diffuser in front of the lens and light the flat-field source",
        "switch off the flat-field source and remove the diffuser",
    ]
    layout = CampaignLayout(folder)
    assert not layout.run_path(10.0, "flat").exists()  # once per campaign (flat.scope = "campaign")
    with open_run(layout.run_path(None, "flat")) as f:
        level = f["camera/flat_level"]
        assert level.attrs["units"] == "s" and level.shape == (192,)
        np.testing.assert_allclose(np.unique(level[...]), GATES_S, rtol=1e-9)
        frames = f["camera/frames"][...].astype(float)
        means = [frames[level[...] == g].mean() for g in GATES_S]
        assert (
            np.all(np.diff(means) > 0) and 2500 < means[-1] < 3900
        )  # the source's light grows with the gate
        assert list(f["camera"].attrs["flat_gate_widths_s"]) == pytest.approx(GATES_S)
    with open_run(layout.run_path(10.0, "dark")) as dark, open_run(layout.run_path(10.0, "background")) as bg:
        d, b = dark["camera/frames"][...].mean(axis=0), bg["camera/frames"][...].mean(axis=0)
    assert 50 < np.median(d) < 70 and (b - d).max() > 100  # the glow is in the background, not the dark


def test_the_runs_recover_the_simulated_gain_map(with_defects):
    folder, _, truth = with_defects
    inputs = view_inputs(folder, 10.0, PreprocessConfig())
    good = ~truth.bad_pixels
    gain = inputs.response.gain
    error = np.abs(gain[good] / truth.gain[good] - 1.0)
    # the view has no flat.h5 of its own: the campaign's is used; 32 frames per level of shot noise
    assert np.sqrt(np.mean(error**2)) < 0.03 and inputs.response.level_units == "s"
    assert np.abs(inputs.dark - truth.dark)[good].max() < 6.0


def test_without_defects_dark_frames_are_the_plain_offset(tmp_path):
    _, truth = record_cold_view(tmp_path, defects=False)
    assert truth is None
    with open_run(CampaignLayout(tmp_path).run_path(10.0, "dark")) as f:
        dark = f["camera/frames"][...].astype(float)
    assert abs(dark.mean() - 40.0) < 0.5 and dark.max() < 80  # no fixed pattern, no hot pixel


def test_flat_runs_need_a_gate_that_follows_the_shutter(tmp_path):
    text = PLAN_TOML.format(views="{angle_deg = 10.0}") + COLD
    (tmp_path / "campaign.toml").write_text(text, encoding="utf-8")
    plan = load_plan(tmp_path / "campaign.toml")
    data = fast_rig().model_dump(mode="json", exclude_none=True)
    data["intensifier"]["gate_source"] = "external"
    with pytest.raises(
        ConfigError, match="flat.enabled: the flat levels are stepped by the intensifier gate"
    ):
        check_plan_against_rig(plan, validate(RigConfig, data, "<rig>"))
    with pytest.raises(ConfigError, match="longer than the frame period"):
        (tmp_path / "campaign.toml").write_text(text + "frame_rate_hz = 2000\n", encoding="utf-8")
        load_plan(tmp_path / "campaign.toml")
