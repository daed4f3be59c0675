"""The ``sim`` section: present only in a simulated rig; parameters of the simulated physics."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, PositiveFloat, field_validator

from foundation.config.acoustics_sim import AcousticsSim
from foundation.config.base import Section

ALICAT_DIALECTS = ("10v20", "5v12")
"""Firmware dialects the Alicat emulator speaks."""


class Sim(Section):
    """Simulated-rig settings. A rig file with this section is a simulated rig."""

    seed: int = Field(2018, ge=0, description="seed of every random choice of the simulator")
    clock_speed: PositiveFloat = Field(
        10.0,
        description="simulated seconds per real second (the solenoid's heartbeat and the relay's watchdog stay "
        "real seconds at any speed: docs/safety.md)",
    )
    link: str = Field(
        "sim://simlink",
        description="simulator link (SimLinkServer) of devices without a wire of their own: 'host:port' of a "
        "running `ctc sim serve`, or 'sim://simlink' for the simulator the CLI starts in-process",
    )
    alicat_firmware: dict[str, str] = Field(
        default_factory=dict,
        description="firmware dialect the emulator speaks per MFC name (default '10v20')",
    )
    mfc_tau_s: PositiveFloat = Field(
        0.1, description="time constant of the simulated MFC valves, s (Alicat: ~100 ms control response)"
    )
    chamber_hot: bool = Field(
        False,
        description="the simulated chamber's acoustics are hot (burning) whether or not the simulated flame "
        "is lit: forcing can be tuned hot without lighting it (`ctc tune-forcing --sim --hot` sets it)",
    )

    frame_source: Literal["synthetic", "flame"] = Field(
        "synthetic",
        description="what the simulated camera sees: 'synthetic' (sim.flame_frames, a cheap 2D stand-in) or "
        "'flame' (sim.flame_camera: the 3D V-flame rendered through the quartz enclosure, about 1 s per "
        "view angle and frame shape the first time)",
    )
    flame_voxels_per_mm: PositiveFloat = Field(
        2.0, le=8.0, description="voxel density at which the 'flame' source renders the flame"
    )
    flame_reflection_fraction: float = Field(
        0.0,
        ge=0.0,
        le=0.5,
        description="'flame' source: fraction of the flame's emission seen again mirrored behind it (a "
        "self-reflection); 0 = none",
    )
    view_angle_deg: float = Field(
        0.0,
        description="hinge angle the simulated camera starts at (then set over the link: "
        "camera.set_view_angle); the real camera is moved by hand",
    )
    camera_defects: bool = Field(
        False,
        description="the simulated camera adds the defects of an intensified camera (sim.camera_defects, "
        "drawn from seed): dark offset and fixed patterns, background glow, gain map, per-pixel "
        "non-linearity, hot and dead pixels; its dark, background and flat runs carry what removes them",
    )
    flat_field_counts_per_s: PositiveFloat = Field(
        3.3e6,
        description="light of the simulated flat-field source behind the diffuser, defect-free counts per "
        "second of intensifier gate (3300 counts at a 1 ms gate)",
    )

    @field_validator("alicat_firmware")
    @classmethod
    def _dialects(cls, value: dict[str, str]) -> dict[str, str]:
        for name, dialect in value.items():
            if dialect not in ALICAT_DIALECTS:
                raise ValueError(f"{name} = {dialect!r}: allowed {', '.join(ALICAT_DIALECTS)}")
        return value

    @field_validator("link")
    @classmethod
    def _link(cls, value: str) -> str:
        if not value.startswith("sim://"):
            host, sep, port = value.rpartition(":")
            if not sep or not host or not port.isdigit():
                raise ValueError("expected 'host:port' or 'sim://...'")
        return value

    acoustics: AcousticsSim = Field(default_factory=AcousticsSim)
