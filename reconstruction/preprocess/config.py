"""The correction chain as data: which steps run, with which thresholds, crop and masks.

A :class:`PreprocessConfig` is a strict config section (unknown keys refused) that a campaign file can
hold as a ``[preprocess]`` table; :meth:`PreprocessConfig.to_dict` is what every processed output
records. Every step can be switched off for comparison.

A step that needs a measured input (:data:`STEP_INPUTS`) may also be ``None``, "auto": on when its input
was measured, off when not (:meth:`PreprocessConfig.resolved`). The library's own default is ``True``
(strict: a missing input is an error naming the step); the campaign pipeline's ``[preprocess]`` table
defaults every such step to auto (:meth:`PreprocessConfig.auto`), so that a step written ``true`` is
required and one left out runs whenever the view has its run.
"""

from __future__ import annotations

import json
from typing import Literal

from pydantic import Field, PositiveFloat, model_validator

from foundation.config.base import Section

STEP_ORDER = ("dark", "linearity", "flat", "background", "hot_pixels", "clip", "crop", "masks")
"""The order the steps run in (a switched-off step is skipped)."""

STEP_INPUTS = {
    "dark": ("dark",),
    "linearity": ("response",),
    "flat": ("response",),
    "background": ("background",),
    "hot_pixels": ("dark", "response"),
}
"""The inputs each switchable step uses (``hot_pixels``: either of them) and that ``None`` (auto) looks for."""


class Crop(Section):
    """Rows and columns kept, as half-open ``[start, stop)`` pixel ranges of the full sensor image."""

    rows: tuple[int, int] = Field(description="first and one-past-last row kept")
    cols: tuple[int, int] = Field(description="first and one-past-last column kept")

    @model_validator(mode="after")
    def _ordered(self) -> Crop:
        for name, (start, stop) in (("rows", self.rows), ("cols", self.cols)):
            if not 0 <= start < stop:
                raise ValueError(f"crop.{name} = [{start}, {stop}] must satisfy 0 <= start < stop")
        return self


class MaskRegion(Section):
    """A region of the image left out of the reconstruction (the burner, walls, the painted enclosure).

    Given either as a polygon of ``(u, v)`` vertices in full-sensor pixels (u right, v down, pixel
    centres at integers; a pixel is in the region when its centre is) or as an image file (``.png``,
    ``.tif``, ``.npy``) of the full sensor's shape whose non-zero pixels are the region.
    """

    name: str
    kind: Literal["burner", "walls", "painted_enclosure", "other"] = "other"
    polygon_px: list[tuple[float, float]] | None = None
    image_file: str | None = None
    view_angle_deg: float | None = Field(None, description="the view it belongs to; None = every view")

    @model_validator(mode="after")
    def _one_source(self) -> MaskRegion:
        if (self.polygon_px is None) == (self.image_file is None):
            raise ValueError(f"mask {self.name!r}: give exactly one of polygon_px and image_file")
        if self.polygon_px is not None and len(self.polygon_px) < 3:
            raise ValueError(
                f"mask {self.name!r}: polygon_px has {len(self.polygon_px)} vertices, needs >= 3"
            )
        return self


class PreprocessConfig(Section):
    """Which corrections run (in :data:`STEP_ORDER`) and their parameters."""

    dark: bool | None = Field(True, description="subtract the mean dark frame (None: when measured)")
    linearity: bool | None = Field(
        True,
        description="per-pixel linearity correction, runs per frame (None: when a flat run was measured)",
    )
    flat: bool | None = Field(True, description="divide by the intensifier gain map (None: when measured)")
    background: bool | None = Field(
        True, description="subtract the background (glow) image, in corrected units (None: when measured)"
    )
    hot_pixels: bool | None = Field(
        True,
        description="replace hot/dead pixels by the mean of good neighbours (None: when dark or flat measured)",
    )
    clip: bool = Field(True, description="raise values below clip_epsilon_counts to it (never to zero)")
    clip_epsilon_counts: PositiveFloat = Field(
        0.01, description="floor of the corrected image, counts: small but > 0 so MART never sees ln(0)"
    )
    hot_sigma: PositiveFloat = Field(
        8.0, description="hot pixel: dark level above its 3x3 median by this many robust sigmas"
    )
    dead_gain_below: PositiveFloat = Field(0.3, description="dead pixel: gain below this (median gain 1)")
    hot_gain_above: PositiveFloat = Field(3.0, description="bad pixel: gain above this")
    max_fit_residual: PositiveFloat = Field(
        0.02, description="bad pixel: linearity fit RMS residual above this fraction of the top flat level"
    )
    linearity_degree: int = Field(3, ge=1, le=3, description="degree of the per-pixel inverse polynomial")
    crop: Crop | None = None
    masks: list[MaskRegion] = Field(default_factory=list)

    @classmethod
    def auto(cls, **fields: object) -> PreprocessConfig:
        """A config whose input-needing steps not given in ``fields`` are auto (``None``)."""
        return cls(**{step: None for step in STEP_INPUTS} | fields)

    def resolved(self, available: set[str] | frozenset[str]) -> PreprocessConfig:
        """A copy with every auto (``None``) step decided: on when one of its inputs is in ``available``."""
        update = {
            step: any(name in available for name in names)
            for step, names in STEP_INPUTS.items()
            if getattr(self, step) is None
        }
        return self.model_copy(update=update) if update else self

    def enabled_steps(self) -> list[str]:
        """The steps that run, in order (an auto step counts as off until :meth:`resolved`)."""
        on = {
            "dark": self.dark is True,
            "linearity": self.linearity is True,
            "flat": self.flat is True,
            "background": self.background is True,
            "hot_pixels": self.hot_pixels is True,
            "clip": self.clip,
            "crop": self.crop is not None,
            "masks": bool(self.masks),
        }
        return [step for step in STEP_ORDER if on[step]]

    def without(self, *steps: str) -> PreprocessConfig:
        """A copy with the named steps switched off (``crop`` -> None, ``masks`` -> [])."""
        unknown = set(steps) - set(STEP_ORDER)
        if unknown:
            raise ValueError(f"unknown steps {sorted(unknown)}; steps are {', '.join(STEP_ORDER)}")
        update = {s: (None if s == "crop" else [] if s == "masks" else False) for s in steps}
        return self.model_copy(update=update)

    def to_dict(self) -> dict:
        """Plain JSON-able description (recorded in every processed output)."""
        return self.model_dump(mode="json")

    def to_json(self) -> str:
        """:meth:`to_dict` as one JSON string (an HDF5 attribute)."""
        return json.dumps(self.to_dict(), sort_keys=True)
