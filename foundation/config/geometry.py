"""Geometry sections: ``burners``, ``annulus`` and ``enclosure`` (thesis 4.3, docs/conventions.md)."""

from __future__ import annotations

from pydantic import Field, PositiveFloat, model_validator

from foundation.config.base import Section


class Burners(Section):
    """The burners of the annulus; all but ``open_count`` positions are blocked."""

    positions: int = Field(18, ge=1, le=36, description="burner positions on the pitch circle")
    open_count: int = Field(3, ge=1, le=36, description="burners open for this campaign")
    azimuths_deg: list[float] = Field(
        default_factory=lambda: [0.0, 120.0, 240.0],
        description="annulus azimuth of each open burner, deg, ACW from above, 0 = investigated burner",
    )
    tube_diameter_mm: PositiveFloat = 18.0
    tube_length_mm: PositiveFloat = 150.0
    bluff_body_diameter_mm: PositiveFloat = 13.0

    @model_validator(mode="after")
    def _consistent(self) -> Burners:
        if self.open_count > self.positions:
            raise ValueError(f"open_count = {self.open_count} exceeds positions = {self.positions}")
        if len(self.azimuths_deg) != self.open_count:
            raise ValueError(
                f"azimuths_deg has {len(self.azimuths_deg)} entries; open_count = {self.open_count}"
            )
        if self.bluff_body_diameter_mm >= self.tube_diameter_mm:
            raise ValueError(
                f"bluff_body_diameter_mm = {self.bluff_body_diameter_mm} must be smaller than "
                f"tube_diameter_mm = {self.tube_diameter_mm}"
            )
        return self

    @property
    def annular_area_mm2(self) -> float:
        """Flow area of one burner: the annular gap between tube and bluff body, mm^2."""
        from math import pi

        return pi / 4.0 * (self.tube_diameter_mm**2 - self.bluff_body_diameter_mm**2)


class Annulus(Section):
    """The annular chamber in the global frame (axis parallel to Y)."""

    pitch_radius_mm: PositiveFloat = 85.0
    outer_diameter_mm: PositiveFloat = 210.0
    inner_diameter_mm: PositiveFloat = 130.0
    axis_z_mm: float = Field(
        -85.0, description="Z of the annulus axis; the investigated burner is at the origin"
    )
    optical_height_mm: PositiveFloat = 50.0
    speed_of_sound_m_s: PositiveFloat = Field(347.0, description="in the burner tubes (cold premix)")


class Enclosure(Section):
    """The quartz enclosure the camera looks through."""

    outer_diameter_mm: PositiveFloat = 210.0
    wall_thickness_mm: PositiveFloat = 3.0
    material: str = Field("fused_silica", pattern="^(fused_silica|none)$")
    painted_fraction: float = Field(
        2.0 / 3.0, ge=0.0, le=1.0, description="share of the inner surface painted matt black"
    )
