"""Run the demo: start the simulated rig, tune, record a campaign, process it, score it, report.

Everything goes through the same code a real campaign uses: the drivers on the simulator's real
endpoints (pseudo-terminals, loopback), the sequencer with its procedures and interlocks, the
pipeline. Only three things are the simulator's: the rig it starts, the simulated operator that does
the prompts' manual steps (``sim.operator``), and the true flame the reconstructions are scored on.
"""

from __future__ import annotations

import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from acquisition.campaign_log import campaign_log
from acquisition.instrument_snapshot import write_snapshot
from acquisition.plan import CampaignPlan
from acquisition.sequencer import Acquisition
from acquisition.tuning import TuningOptions, TuningResult, TuningTarget, drive_groups, tune_forcing
from acquisition.tuning_log import TuningRunLog
from ctc.demo.preset import DemoPreset
from ctc.demo.scoring import Scores, score
from ctc.live_endpoints import rig_clock
from ctc.rig_session import forcing_devices, rig_devices
from foundation.config import RigConfig, default_sim_rig
from foundation.config.writer import dump_toml
from foundation.errors import CtcError
from foundation.layout import CampaignLayout
from foundation.runfile import RunWriter
from reconstruction.pipeline import ProcessResult, process_campaign
from reconstruction.pipeline.config import ProcessConfig
from reconstruction.preprocess.config import STEP_INPUTS
from sim.flame_camera import PlateState
from sim.operator import SimulatedOperator
from sim.serve import running_sim_rig

log = logging.getLogger(__name__)

FORCING_FREQ_HZ = 955.0


class DemoDiskError(CtcError):
    """Not enough free disk for the chosen preset."""


class DemoOutputError(CtcError):
    """The output folder already holds a demo (or anything else)."""


@dataclass
class DemoOutcome:
    """What the demo did, for the report."""

    preset: DemoPreset
    out: Path
    campaign_dir: Path
    cold_tuning: TuningResult
    processed: ProcessResult
    scores: Scores
    timings_s: dict[str, float] = field(default_factory=dict)
    uncorrected: tuple[ProcessResult, Scores] | None = None
    """The same campaign processed without image correction (``--compare-uncorrected``)."""


def check_output_folder(out: Path) -> None:
    """Refuse an output folder that already holds something (a finished or a failed demo).

    A demo is not resumed: the simulator's true flame of the frames already recorded lives only in the
    process that recorded them, and the scores need it.
    """
    if out.is_dir() and any(out.iterdir()):
        raise DemoOutputError(
            f"--out {str(out)!r} is not empty (a demo records a fresh campaign and cannot resume one: the "
            "simulator's true flame of earlier runs is not stored); remove it or choose another --out"
        )


def check_disk(preset: DemoPreset, out: Path) -> None:
    """Refuse, with the numbers, when the output folder's disk cannot hold the campaign (creates nothing)."""
    existing = out.absolute()
    while not existing.exists():
        existing = existing.parent
    free_gb = shutil.disk_usage(existing).free / 1e9
    if free_gb < preset.disk_needed_gb:
        raise DemoDiskError(
            f"the {preset.name} demo needs about {preset.disk_needed_gb:.0f} GB of free disk in {out}; "
            f"it has {free_gb:.1f} GB"
        )


def demo_rig(preset: DemoPreset) -> RigConfig:
    """The embedded simulated rig with the rendered flame as the camera's frame source, seen through a
    camera with every defect of an intensified camera (``sim.camera_defects``)."""
    rig = default_sim_rig()
    sim = rig.sim.model_copy(
        update={"frame_source": "flame", "flame_voxels_per_mm": preset.frame_source_voxels_per_mm,
                "camera_defects": True}
    )  # fmt: skip
    safety = rig.safety.model_copy(update={"cool_down_s": preset.cool_down_s})
    return rig.model_copy(update={"sim": sim, "safety": safety})


def prerender(model, preset: DemoPreset, shape: tuple[int, int]) -> None:
    """Render the simulated camera's basis images of every view before any fuel flows.

    The renderer holds the interpreter for seconds; done during a hot run it could starve the
    solenoid's heartbeat thread, and the watchdog would (rightly) cut the fuel.
    """
    frames = model.frame_source
    frames.cached_views = 2 * len(preset.views_deg)
    for angle in preset.views_deg:
        for freq in (0.0, FORCING_FREQ_HZ):
            frames.basis_images(angle, shape, freq)


def demo_plan(preset: DemoPreset) -> CampaignPlan:
    """The campaign: every view records calibration, dark, background, unforced and forced runs at the
    preset's counts; the first view's sitting also records the campaign's flat run."""
    return CampaignPlan.model_validate(
        {
            "name": f"ctc demo ({preset.name})",
            "views": [{"angle_deg": a} for a in preset.views_deg],
            "camera": {"resolution": [640, 400], "bit_depth": 12},
            "calibration": {"images": preset.calibration_images},
            "dark": {"enabled": True, "frames": preset.dark_frames, "frame_rate_hz": 100.0},
            "background": {"enabled": True, "frames": preset.dark_frames, "frame_rate_hz": 100.0},
            "flat": {"enabled": True, "frames_per_level": preset.flat_frames_per_level},
            "unforced": {"frames": preset.unforced_frames, "frame_rate_hz": 100.0},
            "forced": {
                "frames": preset.forced_frames,
                "frame_rate_hz": 10000.0,
                "pressure_sample_rate_hz": 51200.0,
                "freq_hz": FORCING_FREQ_HZ,
                "target_spin_ratio": preset.target_spin_ratio,
                "amplitude_pa": preset.amplitude_pa,
            },
        }
    )


UNCORRECTED = {step: False for step in STEP_INPUTS}
"""``[preprocess]`` with every correction that needs a measured input off (the comparison)."""


def process_config(preset: DemoPreset, preprocess: dict | None = None) -> ProcessConfig:
    """The pipeline's settings for the demo (the experiment's volume at the preset's resolution); the
    correction chain is the pipeline's default (every step whose run was recorded) unless ``preprocess``
    (a ``[preprocess]`` table) says otherwise."""
    return ProcessConfig.model_validate(
        {
            "preprocess": preprocess or {},
            "phase": {"bins": preset.phases, "freq_hz": FORCING_FREQ_HZ},
            "grid": {"voxels_per_mm": preset.voxels_per_mm},
            # where the simulated operator puts the plate, as the repositioning device does on the rig
            "calibration": {"placement_origin_mm": list(PlateState().placement.origin_mm)},
            "reconstruction": {"iterations": preset.iterations, "smooth_sigma_voxels": 1.0},
        }
    )


def _tune_cold(
    live: RigConfig, clock, layout: CampaignLayout, preset: DemoPreset, rig_toml: str
) -> TuningResult:
    target = TuningTarget(preset.target_spin_ratio, preset.amplitude_pa, FORCING_FREQ_HZ)
    with forcing_devices(live) as (output, recorder):
        options = TuningOptions(
            max_amplitude_vpp=min(live.fgen.limits.max_amplitude_vpp, output.amplitude_limit_vpp)
        )
        with RunWriter(layout.tuning_dir / "cold.h5", "tuning", rig_toml=rig_toml, overwrite=True) as writer:
            write_snapshot(writer, {"fgen": output, "daq": recorder.daq})
            result = tune_forcing(output, recorder, drive_groups(live.speakers), target, clock, options,
                                  TuningRunLog(writer))  # fmt: skip
        output.outputs_off()
    return result


def run_demo(
    preset: DemoPreset, out: Path, *, progress: bool = True, compare_uncorrected: bool = False
) -> DemoOutcome:
    """Record, process and score a simulated campaign in ``out``; returns what the report needs.

    ``compare_uncorrected``: process and score the same campaign a second time with the image
    corrections off (``out/processed_uncorrected``), to show what the correction chain is worth.
    """
    check_output_folder(out)
    check_disk(preset, out)
    rig = demo_rig(preset)
    rig_toml = dump_toml(rig.model_dump(mode="json", exclude_none=True))
    plan = demo_plan(preset)
    campaign_dir = out / "campaign"
    campaign_dir.mkdir(parents=True, exist_ok=True)
    (campaign_dir / "campaign.toml").write_text(
        dump_toml(plan.model_dump(mode="json", exclude_none=True)), encoding="utf-8"
    )
    layout = CampaignLayout(campaign_dir)
    timings: dict[str, float] = {}
    clock = rig_clock(rig)
    t0 = time.perf_counter()
    with running_sim_rig(rig, clock) as (live, model), campaign_log(layout.log_path):
        prerender(model, preset, (400, 640))
        timings["prerender"] = time.perf_counter() - t0
        cold = _tune_cold(live, clock, layout, preset, rig_toml)
        timings["tune cold"] = time.perf_counter() - t0 - timings["prerender"]
        log.info(
            "cold tuning: SR %.3f, %.0f Pa, converged %s", cold.spin_ratio, cold.amplitude_pa, cold.converged
        )
        operator = SimulatedOperator.connect(live.sim.link)
        with rig_devices(live, clock) as (session_rig, devices):
            acquisition = Acquisition(plan, campaign_dir, session_rig, devices, clock, operator,
                                      rig_toml=rig_toml, progress=progress)  # fmt: skip
            acquisition.check_devices()
            for view in plan.views:
                log.info("demo: recording view %+.0f deg", view.angle_deg)
                acquisition.run_view(view)
        operator.close()
        truth_log = list(model.frame_source.truth_log)
        flame = model.frame_source.flame
    timings["record"] = time.perf_counter() - t0 - timings["tune cold"] - timings["prerender"]
    t1 = time.perf_counter()
    processed = process_campaign(campaign_dir, out / "processed", process_config(preset))
    timings["process"] = time.perf_counter() - t1
    scores = score(processed.results_path, truth_log, flame)
    uncorrected = None
    if compare_uncorrected:
        t2 = time.perf_counter()
        raw = process_campaign(
            campaign_dir, out / "processed_uncorrected", process_config(preset, UNCORRECTED)
        )
        uncorrected = (raw, score(raw.results_path, truth_log, flame))
        timings["process uncorrected"] = time.perf_counter() - t2
    timings["total"] = time.perf_counter() - t0
    return DemoOutcome(preset, out, campaign_dir, cold, processed, scores, timings, uncorrected)
