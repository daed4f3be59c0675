"""Forcing sections: ``fgen`` (the Aim-TTI TGA1244) and ``speakers`` (the horn drivers)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, PositiveFloat, model_validator

from foundation.config.base import Section


class FgenLimits(Section):
    """Limits on the real voltage at the amplifier input, enforced before any command is sent."""

    max_amplitude_vpp: PositiveFloat = Field(2.0, description="largest real Vpp at the amplifier input")
    unverified_amplitude_vpp: PositiveFloat = Field(
        0.5, description="ceiling when the load and amplitude unit cannot be read back"
    )
    min_freq_hz: PositiveFloat = 10.0
    max_freq_hz: PositiveFloat = 5000.0
    max_offset_v: float = Field(0.0, ge=0.0, description="largest |DC offset| allowed, V")

    @model_validator(mode="after")
    def _order(self) -> FgenLimits:
        if self.unverified_amplitude_vpp > self.max_amplitude_vpp:
            raise ValueError("unverified_amplitude_vpp must not exceed max_amplitude_vpp")
        if self.min_freq_hz >= self.max_freq_hz:
            raise ValueError("min_freq_hz must be below max_freq_hz")
        return self


class FgenCommands(Section):
    """TGA1244 command facts no public source settles (docs/protocols.md, "unconfirmed"): set them per unit."""

    freq_mnemonic: str = Field("WAVFREQ", description="frequency command (FREQ on other Aim-TTI models)")
    high_z_token: str = Field("OPEN", description="ZLOAD argument meaning high impedance")
    readback: bool = Field(True, description="the unit answers ZLOAD? and AMPUNIT? (settings verifiable)")
    lock_master_channel: int = Field(1, ge=1, le=4, description="channel set to LOCKMODE MASTER")


class Fgen(Section):
    """The four-channel waveform generator feeding the speaker amplifier."""

    resource: str = Field("ASRL/dev/ttyUSB1::INSTR", description="VISA resource name")
    visa_library: str = Field("@py", description="pyvisa backend: '@py' (pyvisa-py) or a VISA library path")
    baud: int = Field(9600, ge=300, le=115200, description="RS232 baud set on the front panel")
    load: Literal["high", "50", "600"] = Field(
        "high", description="ZLOAD setting; the amplifier input is high-Z"
    )
    limits: FgenLimits = Field(default_factory=FgenLimits)
    timeout_s: PositiveFloat = Field(2.0, description="VISA read timeout for replies, s (real time)")
    probe_timeout_s: PositiveFloat = Field(0.5, description="connect-time probe timeout, s")
    commands: FgenCommands = Field(default_factory=FgenCommands)


class Speakers(Section):
    """Horn drivers above the chamber; each is fed by one fgen channel."""

    azimuths_deg: list[float] = Field(default_factory=lambda: [45.0, 135.0, 225.0, 315.0])
    channels: list[int] = Field(default_factory=lambda: [1, 2, 3, 4], description="fgen channel per speaker")
    pairs: list[tuple[int, int]] = Field(
        default_factory=lambda: [(1, 3), (2, 4)], description="speaker numbers (1-based) driven in anti-phase"
    )
    amplifier_input_max_vpp: PositiveFloat = Field(
        description="rated input of the power amplifier feeding the drivers, Vpp (a fact of the device, "
        "from its manual): the ceiling of fgen.limits.max_amplitude_vpp"
    )

    @model_validator(mode="after")
    def _consistent(self) -> Speakers:
        n = len(self.azimuths_deg)
        if len(self.channels) != n:
            raise ValueError(f"channels has {len(self.channels)} entries, azimuths_deg has {n}")
        if any(not 1 <= c <= 4 for c in self.channels) or len(set(self.channels)) != n:
            raise ValueError(f"channels = {self.channels}: each must be a distinct fgen channel 1..4")
        for pair in self.pairs:
            if any(not 1 <= s <= n for s in pair):
                raise ValueError(f"pair {pair} names a speaker outside 1..{n}")
        return self
