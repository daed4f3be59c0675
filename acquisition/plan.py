"""Campaign plans as data: a TOML file validated against :class:`CampaignPlan`.

A plan names its rig (``rig = "RIG.toml"``, relative to the plan; or ``--rig``/``--sim`` on the command
line), the views (angles in degrees) and the runs each view records. Defaults are the thesis's: 50
calibration images; unforced 1000 frames at 100 Hz; forced 20000 frames at 10 kHz with pressure at
51.2 kHz. :func:`check_plan_against_rig` checks the plan against the rig's camera capability table and
hinge range, the DAQ, the hot-run limit and the flow limits before any device is touched.

The campaign directory is the folder holding the plan (``CAMPAIGN/campaign.toml``; see
:mod:`foundation.layout`).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Literal

from pydantic import Field, PositiveFloat, PositiveInt, model_validator

from acquisition.flows import compute_setpoints
from acquisition.forcing_setting import load_setting
from acquisition.validity import ValidityLimits
from foundation.config import RigConfig
from foundation.config.base import Section
from foundation.config.loader import parse_toml, read_text, validate
from foundation.errors import ConfigError, SafetyError


class PlateSpec(Section):
    """The dual-plane calibration plate (docs/conventions.md)."""

    front_rows: PositiveInt = 11
    front_cols: PositiveInt = 11
    back_rows: PositiveInt = 10
    back_cols: PositiveInt = 10
    spacing_mm: PositiveFloat = 10.0
    plane_offset_mm: PositiveFloat = Field(2.0, description="distance between the two dot planes")
    dot_diameter_mm: PositiveFloat = 1.5


class CameraSettings(Section):
    """Recording settings common to every run of the campaign."""

    resolution: tuple[PositiveInt, PositiveInt] = Field((640, 400), description="(cols, rows)")
    bit_depth: Literal[8, 12, 16] = 12
    shutter_s: PositiveFloat | None = Field(None, description="exposure; default 1 / frame rate")


class CalibrationRun(Section):
    """Calibration images of the plate in the burner."""

    images: PositiveInt = 50
    plate: PlateSpec = Field(default_factory=PlateSpec)
    repeat: bool = Field(
        False, description="a second calibration after repositioning the plate (thesis 6.2.2)"
    )
    frame_rate_hz: PositiveFloat = 50.0


class FramesRun(Section):
    """A run of flame-free frames (dark: lens capped; background: flame out, the lens sees the burner)."""

    enabled: bool = False
    frames: PositiveInt = 100
    frame_rate_hz: PositiveFloat = 100.0


class FlatRun(Section):
    """Intensifier flat fields: a diffuser and a flat-field source in front of the lens, stepped through
    light levels by the intensifier gate (the camera's exposure output gates it, so each level is a
    shutter setting; the light integrated grows linearly with the gate)."""

    enabled: bool = False
    scope: Literal["campaign", "view"] = Field(
        "campaign",
        description="campaign: one flat run (CAMPAIGN/flat.h5) in the first sitting, used by every view; "
        "view: one per view (view_XXX/flat.h5)",
    )
    frames_per_level: PositiveInt = Field(
        64, description="frames averaged per level: the intensifier's shot noise sets the gain map's noise"
    )
    frame_rate_hz: PositiveFloat = 1000.0
    gate_widths_s: list[PositiveFloat] = Field(
        default_factory=lambda: [1 / 20000, 1 / 10000, 1 / 5000, 1 / 3000, 1 / 2000, 1 / 1000],
        min_length=2,
        description="one level per gate width (camera shutter), each at most one frame period; the levels "
        "should span the flame's counts (the response is fitted to them)",
    )

    @model_validator(mode="after")
    def _gates(self) -> FlatRun:
        if len(set(self.gate_widths_s)) != len(self.gate_widths_s):
            raise ValueError(f"gate_widths_s = {self.gate_widths_s}: the levels must differ")
        longest = max(self.gate_widths_s)
        if longest * self.frame_rate_hz > 1.0 + 1e-9:
            raise ValueError(
                f"gate_widths_s: {longest:g} s is longer than the frame period at frame_rate_hz = "
                f"{self.frame_rate_hz:g} Hz"
            )
        return self

    @property
    def frames(self) -> int:
        """Frames of the whole run (every level)."""
        return self.frames_per_level * len(self.gate_widths_s)


class UnforcedRun(Section):
    """The flame without forcing."""

    enabled: bool = True
    frames: PositiveInt = 1000
    frame_rate_hz: PositiveFloat = 100.0


class ForcedRun(Section):
    """The forced flame with synchronised pressure."""

    enabled: bool = True
    frames: PositiveInt = 20000
    frame_rate_hz: PositiveFloat = 10000.0
    pressure_sample_rate_hz: PositiveFloat = 51200.0
    pressure_channels: list[str] = Field(
        default_factory=lambda: ["P1", "P2", "P3"], description="sensor names recorded with the frames"
    )
    freq_hz: PositiveFloat = 955.0
    target_spin_ratio: float | None = Field(
        1.0, ge=-1.0, le=1.0, description="tuned to with the flame lit before the run (without a setting)"
    )
    amplitude_pa: PositiveFloat = 400.0
    setting: str | None = Field(
        None,
        description="a saved forcing setting (TOML from `ctc tune-forcing`, relative to the plan); it is "
        "re-tuned hot to its own target unless retune_hot = false",
    )
    retune_hot: bool = Field(
        True, description="tune again with the flame lit (false: apply the setting as is)"
    )

    @model_validator(mode="after")
    def _forcing_source(self) -> ForcedRun:
        if self.setting is None and self.target_spin_ratio is None:
            raise ValueError("give either target_spin_ratio or setting")
        if not self.pressure_channels:
            raise ValueError("a forced run needs pressure_channels (the phase reference)")
        return self


class Flow(Section):
    """The operating point."""

    velocity_m_s: PositiveFloat = 18.0
    phi: PositiveFloat = 0.95


class View(Section):
    """One camera position; ``runs`` limits which runs it records (default: all enabled)."""

    angle_deg: float
    runs: (
        list[Literal["calibration", "calibration_repeat", "dark", "background", "flat", "unforced", "forced"]]
        | None
    ) = None


class CampaignPlan(Section):
    """A whole campaign: views and the runs each records."""

    name: str = "campaign"
    rig: str | None = Field(None, description="rig file, relative to the plan")
    views: list[View] = Field(min_length=1)
    flow: Flow = Field(default_factory=Flow)
    camera: CameraSettings = Field(default_factory=CameraSettings)
    calibration: CalibrationRun = Field(default_factory=CalibrationRun)
    dark: FramesRun = Field(default_factory=FramesRun)
    background: FramesRun = Field(default_factory=FramesRun)
    flat: FlatRun = Field(default_factory=FlatRun)
    unforced: UnforcedRun = Field(default_factory=UnforcedRun)
    forced: ForcedRun = Field(default_factory=ForcedRun)
    validity: ValidityLimits = Field(default_factory=ValidityLimits)

    @model_validator(mode="after")
    def _unique_views(self) -> CampaignPlan:
        angles = [round(v.angle_deg, 1) for v in self.views]
        if len(set(angles)) != len(angles):
            raise ValueError(f"views repeat an angle: {angles}")
        return self

    def run_view_angle_deg(self, view: View, kind: str) -> float | None:
        """The view angle a run of ``kind`` is filed under for ``view`` (``None``: the campaign's own)."""
        return None if kind == "flat" and self.flat.scope == "campaign" else view.angle_deg

    def runs_of(self, view: View) -> list[str]:
        """Run kinds this view records, in the order they are recorded."""
        enabled = ["calibration"]
        if self.calibration.repeat:
            enabled.append("calibration_repeat")
        enabled += [k for k in ("dark", "background", "flat") if getattr(self, k).enabled]
        enabled += [k for k in ("unforced", "forced") if getattr(self, k).enabled]
        return [k for k in enabled if view.runs is None or k in view.runs]


def load_plan(path: str | Path) -> CampaignPlan:
    """Read and validate a campaign file."""
    source = str(path)
    return validate(CampaignPlan, parse_toml(read_text(path, "campaign file"), source), source)


def _plate_problems(plate: PlateSpec) -> list[str]:
    """The calibration plate's geometry: distinct dots, the back grid inside the front one."""
    problems = []
    if plate.dot_diameter_mm >= plate.spacing_mm:
        problems.append(f"calibration.plate.dot_diameter_mm = {plate.dot_diameter_mm:g}: the dots would touch "
                        f"(spacing_mm = {plate.spacing_mm:g})")  # fmt: skip
    if plate.back_rows > plate.front_rows or plate.back_cols > plate.front_cols:
        problems.append(f"calibration.plate: the back grid {plate.back_rows}x{plate.back_cols} is larger than the "
                        f"front grid {plate.front_rows}x{plate.front_cols}")  # fmt: skip
    if plate.plane_offset_mm >= plate.spacing_mm:
        problems.append(f"calibration.plate.plane_offset_mm = {plate.plane_offset_mm:g}: not less than the dot "
                        f"spacing {plate.spacing_mm:g} mm (the planes would not be told apart)")  # fmt: skip
    return problems


def _file_problems(plan: CampaignPlan, plan_dir: Path) -> list[str]:
    """The files the plan needs: its forcing setting readable and valid, the campaign folder writable."""
    problems = []
    if plan.forced.enabled and plan.forced.setting is not None:
        path = Path(plan.forced.setting)
        path = path if path.is_absolute() else plan_dir / path
        try:
            load_setting(path)
        except ConfigError as exc:
            problems.append(f"forced.setting = {plan.forced.setting!r}: {str(exc).splitlines()[0]}")
    try:
        plan_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=plan_dir):
            pass
    except OSError as exc:
        problems.append(f"campaign folder {str(plan_dir)!r} is not writable: {exc.strerror or exc}")
    return problems


def check_plan_against_rig(
    plan: CampaignPlan, rig: RigConfig, source: str = "campaign", plan_dir: Path | None = None
) -> None:
    """Refuse a plan the rig cannot record, one line per problem naming the key; touches no device.

    With ``plan_dir`` (the campaign folder) the files are checked too: the forcing setting and that the
    folder is writable.
    """
    problems: list[str] = _plate_problems(plan.calibration.plate)
    if plan_dir is not None:
        problems += _file_problems(plan, Path(plan_dir))
    hinge = rig.camera.hinge
    caps = rig.camera.capabilities
    for i, view in enumerate(plan.views):
        if not hinge.min_angle_deg <= view.angle_deg <= hinge.max_angle_deg:
            problems.append(
                f"views[{i}].angle_deg = {view.angle_deg}: outside the hinge range "
                f"{hinge.min_angle_deg}..{hinge.max_angle_deg} deg"
            )
    cols, rows = plan.camera.resolution
    if (cols, rows) not in {tuple(r) for r in caps.resolutions}:
        allowed = ", ".join(f"{c}x{r}" for c, r in caps.resolutions)
        problems.append(f"camera.resolution = {cols}x{rows}: the camera offers {allowed}")
    if plan.camera.bit_depth not in caps.bit_depths:
        problems.append(f"camera.bit_depth = {plan.camera.bit_depth}: the camera offers {caps.bit_depths}")
    runs = {
        "calibration": plan.calibration,
        "dark": plan.dark,
        "background": plan.background,
        "flat": plan.flat,
        "unforced": plan.unforced,
        "forced": plan.forced,
    }
    for key, run in runs.items():
        if key != "calibration" and not run.enabled:
            continue
        rate = run.frame_rate_hz
        if rate not in caps.frame_rates_hz:
            problems.append(
                f"{key}.frame_rate_hz = {rate:g}: the camera offers {[f'{r:g}' for r in caps.frame_rates_hz]}"
            )
        frames = run.images if key == "calibration" else run.frames
        if frames > caps.max_frames:
            name = "images" if key == "calibration" else "frames"
            problems.append(f"{key}.{name} = {frames}: the camera memory holds at most {caps.max_frames}")
    if plan.flat.enabled:
        if rig.intensifier.gate_source != "camera_exposure":
            problems.append(
                f"flat.enabled: the flat levels are stepped by the intensifier gate, but intensifier.gate_source "
                f"= {rig.intensifier.gate_source!r} (the gate does not follow the camera's shutter)"
            )
        short = [g for g in plan.flat.gate_widths_s if g < caps.min_shutter_s]
        if short:
            problems.append(f"flat.gate_widths_s = {short}: shorter than the camera's min_shutter_s = "
                            f"{caps.min_shutter_s:g} s")  # fmt: skip
    if plan.forced.enabled:
        target = rig.safety.pressure_target_problem("forced.amplitude_pa", plan.forced.amplitude_pa)
        if target is not None:
            problems.append(target)
        sensors = {s.name for s in rig.sensors}
        missing = [c for c in plan.forced.pressure_channels if c not in sensors]
        if missing:
            problems.append(f"forced.pressure_channels = {missing}: the rig's sensors are {sorted(sensors)}")
        if plan.forced.pressure_sample_rate_hz > rig.daq.sample_rate_hz:
            problems.append(
                f"forced.pressure_sample_rate_hz = {plan.forced.pressure_sample_rate_hz:g}: "
                f"above the DAQ's {rig.daq.sample_rate_hz:g}"
            )
    for key in ("unforced", "forced"):
        run = runs[key]
        duration_s = run.frames / run.frame_rate_hz
        if run.enabled and duration_s > rig.safety.hot_run_max_s:
            problems.append(
                f"{key}.frames = {run.frames}: {duration_s:g} s at {run.frame_rate_hz:g} Hz is longer than the "
                f"hot-run limit safety.hot_run_max_s = {rig.safety.hot_run_max_s:g} s"
            )
    try:
        compute_setpoints(rig, plan.flow.velocity_m_s, plan.flow.phi)
    except SafetyError as exc:
        problems.append(f"flow (velocity_m_s = {plan.flow.velocity_m_s:g}, phi = {plan.flow.phi:g}): {exc}")
    if problems:
        raise ConfigError("\n".join(f"{source}: {p}" for p in problems))


def resolve_rig_path(plan: CampaignPlan, plan_path: str | Path) -> Path | None:
    """The rig file the plan names, relative to the plan's folder (None when it names none)."""
    if plan.rig is None:
        return None
    rig = Path(plan.rig)
    return rig if rig.is_absolute() else Path(plan_path).parent / rig
