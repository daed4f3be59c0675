"""The phantom study's task file (``study.toml``): one section per study, thesis defaults, three presets.

Every key has a default, so an empty file is the full default study. ``--smoke`` and ``--quick`` start
from reduced presets (:data:`PRESETS`) and the file's keys are applied on top. Unknown keys and bad
values are refused with a message naming the key and what is allowed (:func:`foundation.config.loader.validate`).

Views are numbered 1..N from the most negative view angle, as in the thesis (figure 2.2); MART and SART
process them in that order unless a study changes it.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, NonNegativeFloat, PositiveFloat, PositiveInt, model_validator

from foundation.config.base import Section
from foundation.config.loader import parse_toml, read_text, validate
from reconstruction.algorithms.registry import MethodName

Method = MethodName
PhantomName = Literal["abel", "conical", "tilted", "one_sided", "multi_lobe"]
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
ViewCount = Annotated[int, Field(ge=2, le=90)]
ArcWidth = Annotated[float, Field(gt=0.0, lt=180.0)]


class DomainSection(Section):
    """The phantom's voxel grid (thesis: 12 x 14 x 12 mm centred on the origin at 8 voxels/mm)."""

    x_mm: tuple[float, float] = (-6.0, 6.0)
    y_mm: tuple[float, float] = (-7.0, 7.0)
    z_mm: tuple[float, float] = (-6.0, 6.0)
    voxels_per_mm: PositiveFloat = 8.0


class CamerasSection(Section):
    """Pinhole cameras on an arc in the XZ plane aimed at the origin (thesis 2.1.5, docs/conventions.md)."""

    distance_mm: PositiveFloat = 1000.0
    focal_length_mm: PositiveFloat = 30.0
    pixel_pitch_mm: PositiveFloat = Field(0.0025, description="1 x 1 mm sensor over 400 px")
    image_shape: tuple[PositiveInt, PositiveInt] = Field((400, 400), description="(rows, cols)")
    principal_point_px: tuple[float, float] = Field((200.0, 200.0), description="(u0, v0)")
    sigma_px: PositiveFloat = Field(0.5, description="renderer's Gaussian spread (thesis 2.1.4)")
    supersample: Annotated[
        int, Field(ge=1, le=4, description="renderer's rays per pixel along each axis")
    ] = 2
    noise: NonNegativeFloat = Field(0.0, description="Gaussian noise, fraction of each image's maximum")
    seed: int = 0


class ReconstructionSection(Section):
    """The reconstruction every study uses unless it sweeps these (thesis: MFG + 5 MART, mu = 1)."""

    method: Method = "mart"
    iterations: Annotated[int, Field(ge=0, le=500)] = 5
    relaxation: Annotated[float, Field(gt=0.0, le=2.0)] = 1.0
    first_guess: Literal["mfg", "uniform"] = "mfg"


class ConicalSection(Section):
    """The reference conical flame sheet (:class:`reconstruction.phantoms.ConicalSheetPhantom`)."""

    base_radius_mm: PositiveFloat = 1.5
    half_angle_deg: Annotated[float, Field(ge=0.0, lt=90.0)] = 17.0
    thickness_mm: PositiveFloat = 1.0
    length_mm: PositiveFloat = 12.0
    base_y_mm: float = -6.0
    axis_clear_mm: NonNegativeFloat = 0.5
    threshold: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.2


class AbelSection(Section):
    """The thesis's phantom: inverse Abel transform of a side image (default: our synthetic flame image)."""

    image: str | None = Field(
        None, description="a side image file (PNG...), relative to the study file; None: the synthetic image"
    )
    px_per_mm: PositiveFloat = 10.0
    base_row: float | None = Field(None, description="image row at the flame base (required for a file)")
    axis_col: float | None = Field(None, description="symmetry-axis column; None: the intensity centroid")
    base_y_mm: float = Field(-6.0, description="world height of the image's base row")
    threshold: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.2
    axis_zero_mm: NonNegativeFloat = 0.5
    synthetic_base_radius_mm: PositiveFloat = 1.5
    synthetic_half_angle_deg: Annotated[float, Field(ge=0.0, lt=80.0)] = 17.0
    synthetic_sheet_mm: PositiveFloat = 0.6
    synthetic_height_mm: PositiveFloat = 12.0


class TiltedSection(Section):
    tilt_deg: Annotated[float, Field(ge=0.0, lt=60.0)] = 12.0
    tilt_azimuth_deg: float = 30.0
    offset_x_mm: float = 0.8
    offset_z_mm: float = -0.5


class OneSidedSection(Section):
    amplitude: Fraction = 0.8
    azimuth_deg: float = 0.0
    growth: NonNegativeFloat = 1.0


class MultiLobeSection(Section):
    lobes: Annotated[int, Field(ge=1, le=12)] = 3
    lobe_amplitude_mm: NonNegativeFloat = 1.2
    phase_deg: float = 0.0


class PhantomsSection(Section):
    """Parameters of every phantom; the asymmetric ones disturb the ``conical`` sheet."""

    abel: AbelSection = Field(default_factory=AbelSection)
    conical: ConicalSection = Field(default_factory=ConicalSection)
    tilted: TiltedSection = Field(default_factory=TiltedSection)
    one_sided: OneSidedSection = Field(default_factory=OneSidedSection)
    multi_lobe: MultiLobeSection = Field(default_factory=MultiLobeSection)


class Layout(Section):
    """A camera arc: ``views`` views equally spaced over ``beta_deg`` centred on theta = 0."""

    beta_deg: ArcWidth
    views: ViewCount


class ArcStudy(Section):
    """Arc width x view count (thesis figures 3.1, 3.2 and the slices of figure 3.3)."""

    enabled: bool = True
    phantom: PhantomName = "abel"
    beta_deg: list[ArcWidth] = Field(default_factory=lambda: [60.0 + 10 * k for k in range(9)], min_length=2)
    views: list[ViewCount] = Field(default_factory=lambda: list(range(3, 20)), min_length=2)
    slices: list[Layout] = Field(
        default_factory=lambda: [Layout(beta_deg=b, views=n) for b in (100, 140) for n in (5, 15)]
    )


class PlateSection(Section):
    """The dual-plane dot plate the polynomial cameras are fitted from, at phantom scale."""

    front_shape: tuple[PositiveInt, PositiveInt] = (11, 11)
    back_shape: tuple[PositiveInt, PositiveInt] = (10, 10)
    pitch_mm: PositiveFloat = 1.5
    plane_gap_mm: PositiveFloat = 2.0
    dot_diameter_mm: PositiveFloat = 0.5
    origin_marker_diameter_mm: PositiveFloat | None = Field(
        None,
        description="None: no marker, the origin dot and two neighbours are given (as the thesis's operator)",
    )
    noise_std: NonNegativeFloat = Field(1.0, description="Gaussian noise of the plate image, counts of 200")
    order: Annotated[int, Field(ge=1, le=3)] = 3


class CalibrationModelStudy(Section):
    """Pinhole vs polynomial cameras fitted from rendered plate images (thesis table 3.1)."""

    enabled: bool = True
    phantom: PhantomName = "abel"
    layouts: list[Layout] = Field(
        default_factory=lambda: [Layout(beta_deg=b, views=n) for b in (100, 120, 140) for n in (5, 15)],
        min_length=1,
    )
    plate: PlateSection = Field(default_factory=PlateSection)


class ReflectionStudy(Section):
    """A uniform strip of ``fraction`` of the image's sum in one view (thesis figures 3.4-3.6)."""

    enabled: bool = True
    phantom: PhantomName = "abel"
    layout: Layout = Field(default_factory=lambda: Layout(beta_deg=140, views=15))
    strip_rows: PositiveInt = 50
    strip_cols: PositiveInt = 100
    fractions: list[Fraction] = Field(default_factory=lambda: [0.0, 0.1, 0.25, 0.5], min_length=2)
    mart_views: list[PositiveInt] | Literal["all"] = Field(
        "all", description="1-based views that get the strip, one at a time, under MART"
    )
    other_methods: list[Method] = Field(default_factory=lambda: ["smart", "sart"])
    other_views: list[PositiveInt] = Field(
        default_factory=lambda: [1, 8, 15], description="views given the strip under the other methods"
    )
    other_iterations: dict[str, Annotated[int, Field(ge=1, le=500)]] = Field(
        default_factory=lambda: {"smart": 10, "sart": 5, "sirt": 20},
        description="iterations per other method (they converge at different rates)",
    )


class ShiftStudy(Section):
    """A uniform calibration error: one view's image shifted by ``shift_px`` (figures 3.7, 3.8)."""

    enabled: bool = True
    phantom: PhantomName = "abel"
    layout: Layout = Field(default_factory=lambda: Layout(beta_deg=140, views=15))
    shift_px: list[NonNegativeFloat] = Field(
        default_factory=lambda: [0.0, 0.5, 1.0, 2.0, 3.0, 4.0], min_length=2
    )
    direction_deg: float = Field(
        0.0, description="shift direction in the image: 0 = +u (right), 90 = -v (up)"
    )
    views: list[PositiveInt] = Field(default_factory=lambda: [1, 4, 8, 13, 14, 15])
    swap: tuple[PositiveInt, PositiveInt] = Field(
        (8, 15), description="views exchanged in the processing order"
    )


class AlgorithmStudy(Section):
    """MART vs SMART vs SART vs SIRT against iterations and relaxation (thesis 6.2.4, 6.2.5)."""

    enabled: bool = True
    phantoms: list[PhantomName] = Field(
        default_factory=lambda: ["abel", "tilted", "one_sided", "multi_lobe"], min_length=1
    )
    layout: Layout = Field(default_factory=lambda: Layout(beta_deg=120, views=13))
    methods: list[Method] = Field(default_factory=lambda: ["mart", "smart", "sart", "sirt"], min_length=1)
    iterations: list[Annotated[int, Field(ge=1, le=500)]] = Field(
        default_factory=lambda: [1, 5, 20], min_length=1
    )
    relaxation: list[Annotated[float, Field(gt=0.0, le=2.0)]] = Field(
        default_factory=lambda: [0.5, 1.0], min_length=1
    )


class ExperimentStudy(Section):
    """The experiment's own layout (docs/conventions.md): 13 or 15 views over 120/140 degrees, 600 mm, 7 px/mm."""

    enabled: bool = True
    phantoms: list[PhantomName] = Field(
        default_factory=lambda: ["abel", "tilted", "one_sided", "multi_lobe"], min_length=1
    )
    layouts: list[Layout] = Field(
        default_factory=lambda: [Layout(beta_deg=120, views=13), Layout(beta_deg=140, views=15)], min_length=1
    )
    distance_mm: PositiveFloat = 600.0
    px_per_mm: PositiveFloat = Field(7.0, description="image scale at the flame")
    pixel_pitch_mm: PositiveFloat = Field(0.020, description="Photron SA1.1: 20 um pixels")
    image_shape: tuple[PositiveInt, PositiveInt] = Field((400, 640), description="(rows, cols)")
    methods: list[Method] = Field(default_factory=lambda: ["mart", "smart"], min_length=1)
    smart_iterations: Annotated[int, Field(ge=1, le=500)] = 10


class StudyConfig(Section):
    """The whole phantom study."""

    workers: Annotated[int, Field(ge=0, le=64)] = Field(2, description="processes; 0 runs in this process")
    keep_scene: bool = Field(False, description="keep the phantoms and rendered images (OUT/scene/*.npy)")
    domain: DomainSection = Field(default_factory=DomainSection)
    cameras: CamerasSection = Field(default_factory=CamerasSection)
    reconstruction: ReconstructionSection = Field(default_factory=ReconstructionSection)
    phantoms: PhantomsSection = Field(default_factory=PhantomsSection)
    arc: ArcStudy = Field(default_factory=ArcStudy)
    calibration_model: CalibrationModelStudy = Field(default_factory=CalibrationModelStudy)
    reflection: ReflectionStudy = Field(default_factory=ReflectionStudy)
    shift: ShiftStudy = Field(default_factory=ShiftStudy)
    algorithms: AlgorithmStudy = Field(default_factory=AlgorithmStudy)
    experiment: ExperimentStudy = Field(default_factory=ExperimentStudy)

    @model_validator(mode="after")
    def _views_in_layouts(self) -> StudyConfig:
        for name, study, keys in (
            ("reflection", self.reflection, ("other_views",)),
            ("shift", self.shift, ("views", "swap")),
        ):
            n = study.layout.views
            for key in keys + (("mart_views",) if name == "reflection" else ()):
                views = getattr(study, key)
                if views == "all":
                    continue
                bad = [v for v in views if not 1 <= v <= n]
                if bad:
                    raise ValueError(
                        f"{name}.{key} = {list(views)}: views are numbered 1..{n} (the layout has {n} views)"
                    )
        for method in self.reflection.other_methods:
            if method not in self.reflection.other_iterations:
                raise ValueError(
                    f"reflection.other_iterations has no entry for {method!r} "
                    f"(keys: {', '.join(self.reflection.other_iterations)})"
                )
        return self


STUDIES = ("arc", "calibration_model", "reflection", "shift", "algorithms", "experiment")

# at the quick preset's 6 px/mm: dots of 6 px, and a plane gap that keeps the two lattices apart at 70 deg
QUICK_PLATE = {
    "front_shape": [6, 6],
    "back_shape": [5, 5],
    "pitch_mm": 2.5,
    "dot_diameter_mm": 1.0,
    "plane_gap_mm": 1.0,
}

PRESETS: dict[str, dict] = {
    "full": {},
    "quick": {  # the thesis set-up scaled down by 2: half the voxels and pixels per mm, same ratio
        "domain": {"voxels_per_mm": 4.0},
        "cameras": {"pixel_pitch_mm": 0.005, "image_shape": [200, 200], "principal_point_px": [100.0, 100.0]},
        "arc": {"beta_deg": [60, 80, 100, 120, 140], "views": [3, 5, 9, 15, 19]},
        "calibration_model": {
            "layouts": [{"beta_deg": 100, "views": 5}, {"beta_deg": 140, "views": 15}],
            "plate": QUICK_PLATE,
        },
        "reflection": {
            "fractions": [0.0, 0.25, 0.5],
            "mart_views": [1, 8, 11, 13, 15],
            "strip_rows": 25,
            "strip_cols": 50,
        },
        "shift": {"shift_px": [0.0, 1.0, 3.0], "views": [1, 8, 15]},
        "algorithms": {"phantoms": ["abel", "one_sided"]},
        "experiment": {"phantoms": ["abel", "tilted"]},
    },
    "smoke": {
        "domain": {"voxels_per_mm": 3.0},
        "cameras": {"pixel_pitch_mm": 1 / 150, "image_shape": [150, 150], "principal_point_px": [75.0, 75.0]},
        "arc": {
            "beta_deg": [60, 140],
            "views": [5, 9],
            "slices": [{"beta_deg": 60, "views": 5}, {"beta_deg": 140, "views": 9}],
        },
        "calibration_model": {"enabled": False},  # plate dots too small to find at 5 px/mm
        "reflection": {
            "layout": {"beta_deg": 140, "views": 9},
            "fractions": [0.0, 0.4],
            "mart_views": [1, 9],
            "other_views": [1, 9],
            "strip_rows": 19,
            "strip_cols": 38,
            "other_methods": ["smart", "sart", "sirt"],
            "other_iterations": {"smart": 10, "sart": 5, "sirt": 10},
        },
        "shift": {
            "layout": {"beta_deg": 140, "views": 9},
            "shift_px": [0.0, 2.0],
            "views": [5, 9],
            "swap": [5, 9],
        },
        "algorithms": {
            "phantoms": ["one_sided"],
            "methods": ["mart", "smart", "sart", "sirt"],
            "iterations": [2],
            "relaxation": [1.0],
        },
        "experiment": {
            "phantoms": ["abel"],
            "layouts": [{"beta_deg": 120, "views": 13}],
            "methods": ["mart"],
        },
    },
}


def _merge(base: dict, override: dict) -> dict:
    """``override`` applied on ``base``, table by table (lists and values replace)."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_study_config(path: str | Path | None = None, preset: str = "full") -> StudyConfig:
    """The study configuration: ``preset`` (``full``, ``quick`` or ``smoke``) with the file's keys on top."""
    if preset not in PRESETS:
        raise ValueError(f"preset = {preset!r}: must be one of {', '.join(PRESETS)}")
    data: dict = {}
    source = f"<{preset} preset>"
    if path is not None:
        source = str(path)
        data = parse_toml(read_text(path, "phantom study config"), source)
        image = data.get("phantoms", {}).get("abel", {}).get("image")
        if isinstance(image, str) and not Path(image).is_absolute():  # relative to the study file
            data["phantoms"]["abel"]["image"] = str(Path(path).resolve().parent / image)
    return validate(StudyConfig, _merge(PRESETS[preset], data), source)


def study_config_from_text(text: str, preset: str = "full", source: str = "<study>") -> StudyConfig:
    """Like :func:`load_study_config`, from TOML text."""
    return validate(StudyConfig, _merge(PRESETS[preset], parse_toml(text, source)), source)
