"""The processing configuration (a TOML task file): what ``ctc process`` does with a campaign.

Every table has defaults (the thesis's choices where it gives them, ours otherwise), unknown keys are
refused and every value is range-checked, so a typo never passes silently::

    [phase]
    bins = 12                     # phase bins over the forcing cycle
    reference = "pressure"        # "pressure" (analytic phase) or "drive_fit" (fitted sinusoid)
    reference_sensor = "P1"
    sensor_to_flame_mm = 45.0     # acoustic delay omega L / c added to the sensor phase
    speed_of_sound_m_s = 347.0

    [grid]
    x_mm = [-20.0, 20.0]
    ...
"""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, PositiveFloat, PositiveInt, field_validator, model_validator

from foundation.config.base import Section
from foundation.config.loader import parse_toml, read_text, validate
from reconstruction.algorithms.registry import MethodName
from reconstruction.preprocess.config import STEP_INPUTS, PreprocessConfig


class PhaseSection(Section):
    """How every frame gets its forcing-cycle phase and bin."""

    bins: PositiveInt = Field(12, le=360, description="equal phase bins, bin 0 centred on 0 deg")
    reference: Literal["pressure", "drive_fit"] = Field(
        "pressure",
        description="pressure: analytic phase of the band-passed reference pressure; "
        "drive_fit: phase of the drive-frequency sinusoid fitted to the whole record",
    )
    reference_sensor: str = Field("P1", description="name in /daq sensor_names")
    freq_hz: PositiveFloat | None = Field(None, description="forcing frequency; None: estimated per run")
    sensor_to_flame_mm: float = Field(45.0, ge=0.0, le=1000.0, description="L in the delay omega L / c")
    speed_of_sound_m_s: PositiveFloat = Field(347.0, le=2000.0)
    extra_offset_deg: float = Field(0.0, ge=-360.0, le=360.0, description="added after the acoustic delay")
    envelope_threshold: float = Field(0.3, ge=0.0, lt=1.0, description="fraction of the median envelope")
    edge_cycles: float = Field(5.0, ge=0.0, le=1000.0, description="cycles left out at each record end")
    nodal_bins: PositiveInt = Field(
        1, le=36, description="second binning by nodal-line angle (0..180 deg); 1 = off"
    )


class GridSection(Section):
    """The voxel box (mm, global frame) and resolution."""

    x_mm: tuple[float, float] = (-20.0, 20.0)
    y_mm: tuple[float, float] = (0.0, 50.0)
    z_mm: tuple[float, float] = (-20.0, 20.0)
    voxels_per_mm: PositiveFloat = Field(8.0, le=100.0)


class ReconstructionSection(Section):
    """The tomographic solver and the final treatment of the volumes."""

    method: MethodName = "mart"
    iterations: int = Field(5, ge=0, le=1000)
    relaxation: float = Field(1.0, gt=0.0, le=2.0)
    skip_below: float = Field(
        0.0,
        ge=0.0,
        lt=1.0,
        description="first-guess voxels below this fraction of its maximum start at zero and are skipped "
        "(MART, SMART); 0 = keep all (docs/reconstruction.md: 0.05 is 2.9x faster at experiment scale, "
        "Q 0.0005 lower)",
    )
    smooth_sigma_voxels: float = Field(2.0, ge=0.0, le=50.0, description="Gaussian smoothing; 0 = off")
    scale_volumes_to: float = Field(
        0.0,
        ge=0.0,
        description="one factor for the mean and all phase volumes so the largest is this; 0 = off",
    )


class ScalingSection(Section):
    """Scaling of the averaged images (thesis: largest count 100, one factor for a whole condition)."""

    images_max: float = Field(100.0, ge=0.0, description="0 = no scaling")


class CameraFile(Section):
    """A view's camera from a file instead of its calibration runs (e.g. ``ctc calib two-orientation``)."""

    view_angle_deg: float = Field(ge=-180.0, le=180.0)
    file: str = Field(
        description="a camera JSON file (reconstruction.cameras.io; relative to this config file)"
    )


class CalibrationSection(Section):
    """Camera calibration per view from its calibration run(s), or from a camera file."""

    plate: str = Field("design-dual-plane", description="a named plate (reconstruction.calibration.PLATES)")
    plate_spec: dict[str, Any] | None = Field(None, description="an inline plate (DualPlanePlate fields)")
    placement_origin_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    model: Literal["polynomial", "pinhole", "two_plane"] = "polynomial"
    order: int = Field(3, ge=1, le=3)
    residual_limit_px: PositiveFloat = Field(
        0.5, description="views whose RMS fit residual exceeds it are dropped"
    )
    camera_files: list[CameraFile] = Field(
        default_factory=list,
        description="[[calibration.camera_files]] tables: these views use the stored camera (no calibration "
        "runs needed), e.g. the wide views of a two-orientation calibration",
    )

    @field_validator("camera_files")
    @classmethod
    def _one_file_per_view(cls, files: list[CameraFile]) -> list[CameraFile]:
        angles = [f.view_angle_deg for f in files]
        for k, a in enumerate(angles):
            if any(abs(a - b) < 0.05 for b in angles[:k]):
                raise ValueError(f"view_angle_deg = {a:g} has more than one camera file")
        return files

    def camera_file_for(self, angle_deg: float) -> str | None:
        """The camera file given for the view at ``angle_deg`` (None: calibrate from its runs)."""
        return next((f.file for f in self.camera_files if abs(f.view_angle_deg - angle_deg) < 0.05), None)


class AveragingSection(Section):
    """Streaming averages."""

    chunk_frames: PositiveInt = Field(256, le=100000)


class ViewsSection(Section):
    """Which views to use."""

    expected_deg: list[float] | None = Field(
        None, description="views the campaign should hold; a missing one is reported (default: all found)"
    )
    exclude_deg: list[float] = Field(default_factory=list)
    min_views: int = Field(2, ge=1, le=100)
    min_arc_deg: float = Field(
        60.0,
        ge=0.0,
        le=360.0,
        description="the usable views must span at least this arc (largest minus smallest angle); the "
        "thesis's phantom study: Q falls from 0.96 at 120 deg to 0.91 at 100 deg",
    )


class OutputSection(Section):
    """What is written besides the results file."""

    figures: bool = Field(True, description="write the PNG figures")


class SelfCalibrationSection(Section):
    """Volume self-calibration of the views from their mean images before the reconstructions
    (docs/self-calibration.md); the corrected cameras are used for every volume and stored."""

    enabled: bool = Field(False, description="correct the calibrated cameras from the mean images")
    voxels_per_mm: PositiveFloat = Field(
        5.0,
        le=100.0,
        description="resolution of the judging reconstructions over the grid box; a voxel "
        "should project to at most about 1.5 px (coarser judges see disparities of their own)",
    )
    correction_order: int = Field(1, ge=0, le=2, description="0 shift, 1 affine, 2 quadratic per view")
    max_rounds: int = Field(12, ge=0, le=100)
    tolerance_px: PositiveFloat = Field(0.15, description="shift stage: views below this are left alone")
    warp_tolerance_px: PositiveFloat = Field(0.1, description="warp stage: views below this are left alone")


class ProcessConfig(Section):
    """The whole processing configuration."""

    phase: PhaseSection = Field(default_factory=PhaseSection)
    grid: GridSection = Field(default_factory=GridSection)
    reconstruction: ReconstructionSection = Field(default_factory=ReconstructionSection)
    scaling: ScalingSection = Field(default_factory=ScalingSection)
    calibration: CalibrationSection = Field(default_factory=CalibrationSection)
    averaging: AveragingSection = Field(default_factory=AveragingSection)
    views: ViewsSection = Field(default_factory=ViewsSection)
    output: OutputSection = Field(default_factory=OutputSection)
    preprocess: PreprocessConfig = Field(
        default_factory=PreprocessConfig.auto,
        description="the image correction chain (docs/preprocessing.md); a step left out is on when the view "
        "has its run (dark.h5, background.h5, flat.h5), a step set true must have it, false switches it off",
    )
    self_calibration: SelfCalibrationSection = Field(default_factory=SelfCalibrationSection)

    @field_validator("preprocess", mode="before")
    @classmethod
    def _auto_steps(cls, value: Any) -> Any:
        if isinstance(value, dict):
            return {step: None for step in STEP_INPUTS} | value
        return value

    @field_validator("grid")
    @classmethod
    def _grid_bounds(cls, grid: GridSection) -> GridSection:
        for name in ("x_mm", "y_mm", "z_mm"):
            lo, hi = getattr(grid, name)
            if not hi > lo:
                raise ValueError(f"grid.{name} = {[lo, hi]}: the upper bound must exceed the lower")
        return grid

    @model_validator(mode="after")
    def _plate(self) -> ProcessConfig:
        from reconstruction.calibration import PLATES

        if self.calibration.plate_spec is None and self.calibration.plate not in PLATES:
            raise ValueError(f"calibration.plate = {self.calibration.plate!r}: known plates {sorted(PLATES)}")
        return self

    def to_toml(self) -> str:
        """The configuration as TOML text (stored with the results)."""
        return _to_toml(self.model_dump(mode="json"))

    def digest(self, *sections: str) -> str:
        """A short hash of the named sections (all when none): the cache key's configuration part."""
        data = self.model_dump(mode="json")
        chosen = {k: data[k] for k in (sections or data.keys())}
        return hashlib.blake2b(json.dumps(chosen, sort_keys=True).encode(), digest_size=8).hexdigest()


def load_process_config(path: str | Path | None) -> ProcessConfig:
    """Read and validate a processing config; ``None`` gives the defaults."""
    if path is None:
        return ProcessConfig()
    config = validate(ProcessConfig, parse_toml(read_text(path, "processing config"), str(path)), str(path))
    return files_relative_to(config, Path(path).parent)


def files_relative_to(config: ProcessConfig, folder: Path) -> ProcessConfig:
    """``config`` with every relative file it names (``[[preprocess.masks]]`` ``image_file``,
    ``[[calibration.camera_files]]`` ``file``) made relative to ``folder`` (the config file's), so that
    tasks running elsewhere find them."""

    def resolved(name: str | None) -> str | None:
        return name if name is None or Path(name).is_absolute() else str((folder / name).resolve())

    masks = [m.model_copy(update={"image_file": resolved(m.image_file)}) for m in config.preprocess.masks]
    files = [f.model_copy(update={"file": resolved(f.file)}) for f in config.calibration.camera_files]
    return config.model_copy(update={
        "preprocess": config.preprocess.model_copy(update={"masks": masks}),
        "calibration": config.calibration.model_copy(update={"camera_files": files}),
    })  # fmt: skip


def config_from_toml(text: str, source: str = "<processing config>") -> ProcessConfig:
    """Validate a processing config given as TOML text."""
    return validate(ProcessConfig, parse_toml(text, source), source)


def _to_toml(data: dict[str, Any], prefix: str = "") -> str:
    scalars, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif value is not None:
            scalars.append(f"{key} = {_toml_value(value)}")
    out = []
    if scalars:
        if prefix:
            out.append(f"[{prefix}]")
        out.extend(scalars)
        out.append("")
    for key, value in tables:
        out.append(_to_toml(value, f"{prefix}.{key}" if prefix else key))
    text = "\n".join(out)
    tomllib.loads(text)  # what we store must read back
    return text


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):  # an inline table (e.g. each of preprocess.masks)
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None) + "}"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")
