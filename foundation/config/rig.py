"""The whole rig: one validated model per TOML table."""

from __future__ import annotations

from pydantic import Field, field_validator, model_validator

from foundation.config.base import Section
from foundation.config.camera import Camera, Intensifier
from foundation.config.ceilings import rig_problems
from foundation.config.flame_monitor import FlameMonitor
from foundation.config.flow import Gases, MFCUnit, ReferenceConditions, Safety, Solenoid
from foundation.config.forcing import Fgen, Speakers
from foundation.config.geometry import Annulus, Burners, Enclosure
from foundation.config.live_view import LiveView
from foundation.config.pressure import Daq, Sensor, _default_sensors, check_sensor_names
from foundation.config.sim import Sim


class RigConfig(Section):
    """Everything the package knows about one rig. See ``docs/rig-config.md``."""

    name: str = "annular rig"
    burners: Burners = Field(default_factory=Burners)
    annulus: Annulus = Field(default_factory=Annulus)
    enclosure: Enclosure = Field(default_factory=Enclosure)
    gases: Gases = Field(default_factory=Gases)
    mfc: dict[str, MFCUnit] = Field(default_factory=dict, description="MFC units by name")
    solenoid: Solenoid = Field(default_factory=Solenoid)
    reference_conditions: ReferenceConditions = Field(default_factory=ReferenceConditions)
    safety: Safety = Field(description="required: the limits (no safety value is defaulted)")
    flame_monitor: FlameMonitor = Field(default_factory=FlameMonitor)
    fgen: Fgen = Field(default_factory=Fgen)
    speakers: Speakers = Field(description="required: the drivers and their amplifier's rated input")
    daq: Daq = Field(default_factory=Daq)
    sensors: list[Sensor] = Field(default_factory=_default_sensors)
    camera: Camera = Field(default_factory=Camera)
    intensifier: Intensifier = Field(default_factory=Intensifier)
    live_view: LiveView = Field(default_factory=LiveView)
    sim: Sim | None = Field(None, description="present only for a simulated rig")

    @field_validator("sensors")
    @classmethod
    def _sensors(cls, sensors: list[Sensor]) -> list[Sensor]:
        check_sensor_names(sensors)
        return sensors

    @model_validator(mode="after")
    def _mfc_roles(self) -> RigConfig:
        for name, unit in self.mfc.items():
            expected = self.gases.fuel if unit.role == "fuel" else self.gases.oxidiser
            if unit.gas != expected:
                raise ValueError(f"mfc.{name}: role {unit.role!r} needs gas {expected!r}, got {unit.gas!r}")
        return self

    @model_validator(mode="after")
    def _ceilings(self) -> RigConfig:
        problems = rig_problems(self)
        if problems:
            raise ValueError("\n".join(problems))
        return self

    @property
    def is_simulated(self) -> bool:
        """True when this rig is the simulator (it has a ``[sim]`` table)."""
        return self.sim is not None

    @property
    def flame_backend(self) -> str:
        """The flame monitor in use: ``flame_monitor.backend`` with ``auto`` resolved."""
        backend = self.flame_monitor.backend
        if backend == "auto":
            return "sim" if self.is_simulated else "none"
        return backend

    def mfc_units(self, role: str) -> dict[str, MFCUnit]:
        """The MFC units with ``role`` (``'air'`` or ``'fuel'``), by name."""
        return {name: unit for name, unit in self.mfc.items() if unit.role == role}
