"""The ``sim`` section: present only in a simulated rig; parameters of the simulated physics."""

from __future__ import annotations

from pydantic import Field, PositiveFloat

from ctc.config.acoustics_sim import AcousticsSim
from ctc.config.base import Section


class Sim(Section):
    """Simulated-rig settings. A rig file with this section is a simulated rig."""

    seed: int = Field(2018, ge=0, description="seed of every random choice of the simulator")
    clock_speed: PositiveFloat = Field(20.0, description="simulated seconds per real second")
    acoustics: AcousticsSim = Field(default_factory=AcousticsSim)
