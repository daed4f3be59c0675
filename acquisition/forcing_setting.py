"""A tuned forcing setting saved as TOML, for the sequencer to load, apply and re-tune hot.

Example file (written by :func:`save_setting`)::

    freq_hz = 955.0
    target_sr = 1.0
    target_amplitude_pa = 400.0
    spin_ratio = 0.991
    amplitude_pa = 402.3
    converged = true
    condition = "cold"
    tuned_utc = "2026-12-13T20:00:00.000000Z"

    [[channels]]
    channel = 1
    amplitude_vpp = 0.712
    phase_deg = 0.0
"""

from __future__ import annotations

import math
from pathlib import Path

from pydantic import Field

from acquisition.tuning import TuningResult
from foundation.config.base import Section
from foundation.config.loader import parse_toml, read_text, validate
from foundation.errors import ConfigError
from foundation.runfile import utc_now
from instruments.protocols import ForcingOutput


class ChannelSetting(Section):
    """One generator channel of a setting."""

    channel: int = Field(ge=1, le=4)
    amplitude_vpp: float = Field(ge=0.0, description="real Vpp at the amplifier input")
    phase_deg: float = Field(ge=-180.0, le=180.0)


class ForcingSetting(Section):
    """What the forcing was tuned to and the drives that achieved it."""

    freq_hz: float = Field(gt=0.0)
    target_sr: float = Field(ge=-1.0, le=1.0)
    target_amplitude_pa: float = Field(gt=0.0)
    spin_ratio: float = Field(ge=-1.0, le=1.0, description="measured at the end of the tuning")
    amplitude_pa: float = Field(ge=0.0, description="measured sqrt(A+^2 + A-^2)")
    converged: bool
    condition: str = Field("", description="e.g. 'cold' or 'hot': the chamber state when tuned")
    tuned_utc: str = ""
    channels: list[ChannelSetting]

    @classmethod
    def from_result(cls, result: TuningResult, condition: str = "") -> ForcingSetting:
        """The setting of a tuning's best step."""
        return cls(
            freq_hz=result.target.freq_hz,
            target_sr=result.target.spin_ratio,
            target_amplitude_pa=result.target.amplitude_pa,
            spin_ratio=float(min(1.0, max(-1.0, result.spin_ratio))),
            amplitude_pa=result.amplitude_pa,
            converged=result.converged,
            condition=condition,
            tuned_utc=utc_now(),
            channels=[
                ChannelSetting(channel=c, amplitude_vpp=v, phase_deg=p)
                for c, (v, p) in sorted(result.channels.items())
            ],
        )

    def to_toml(self) -> str:
        """The setting as TOML text (the format :func:`load_setting` reads)."""
        lines = [
            f"{key} = {_toml_value(getattr(self, key))}"
            for key in type(self).model_fields
            if key != "channels"
        ]
        for ch in self.channels:
            lines += ["", "[[channels]]"] + [f"{k} = {_toml_value(v)}" for k, v in ch.model_dump().items()]
        return "\n".join(lines) + "\n"


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigError(f"cannot write the non-finite value {value!r} to a setting file")
        return repr(value)
    text = str(value).replace("\\", "\\\\").replace('"', '\\"')
    return f'"{text}"'


def save_setting(path: str | Path, setting: ForcingSetting) -> Path:
    """Write ``setting`` to ``path`` (TOML); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(setting.to_toml(), encoding="utf-8")
    tmp.replace(path)
    return path


def load_setting(path: str | Path) -> ForcingSetting:
    """Read and validate a setting file."""
    source = str(path)
    return validate(ForcingSetting, parse_toml(read_text(path, "forcing setting"), source), source)


def apply_setting(output: ForcingOutput, setting: ForcingSetting) -> None:
    """Set every channel of ``setting`` on the generator and switch it on."""
    for ch in setting.channels:
        output.set_channel(
            ch.channel,
            freq_hz=setting.freq_hz,
            amplitude_vpp=ch.amplitude_vpp,
            phase_deg=ch.phase_deg,
            output=True,
        )
