"""The forcing setting a forced run records with: a saved setting file, or a tuner run hot first.

A setting is per channel ``(amplitude_vpp, phase_deg)`` at one frequency, with what it achieved
(``spin_ratio``, ``amplitude_pa``, ``converged``). It is saved as JSON next to the campaign's tuning
runs (``tuning/setting_view_-030.0.json``) and recorded in the forced run's ``/forcing`` group.

The sequencer calls a :class:`Tuner` (any callable with this signature) to tune hot before a forced run
when the plan gives a target spin ratio. The closed-loop tuner (``acquisition/tuning.py``,
``tune_forcing``) is wired by the command line; :class:`NominalTuner`, the default until then, applies
the perfect-rig rule of design.md (equal amplitudes, each speaker pair in anti-phase, the pairs 90
degrees apart for a spin, in phase for a standing mode) and reports ``converged = False``: it does not
measure the result.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol

from ctc.config import RigConfig
from ctc.errors import ConfigError
from instruments.forcing import Forcing

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ForcingSetting:
    """Drives per channel and what they achieved."""

    freq_hz: float
    channels: Mapping[int, tuple[float, float]]
    """channel -> (amplitude_vpp real at the amplifier input, phase_deg relative to the master)."""
    spin_ratio: float = math.nan
    amplitude_pa: float = math.nan
    converged: bool = False
    source: str = ""
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        data = asdict(self)
        data["channels"] = {
            str(c): {"amplitude_vpp": v, "phase_deg": p} for c, (v, p) in self.channels.items()
        }
        return data

    @classmethod
    def from_json(cls, data: dict, source: str) -> ForcingSetting:
        try:
            channels = {
                int(c): (float(v["amplitude_vpp"]), float(v["phase_deg"]))
                for c, v in data["channels"].items()
            }
            return cls(
                freq_hz=float(data["freq_hz"]),
                channels=channels,
                spin_ratio=float(data.get("spin_ratio", math.nan)),
                amplitude_pa=float(data.get("amplitude_pa", math.nan)),
                converged=bool(data.get("converged", False)),
                source=source,
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(
                f"{source}: not a forcing setting ({exc}); expected freq_hz and channels"
            ) from None


def save_setting(setting: ForcingSetting, path: Path) -> Path:
    """Write ``setting`` as JSON (atomically)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(setting.to_json(), indent=1), encoding="utf-8")
    tmp.replace(path)
    return path


def load_setting(path: Path) -> ForcingSetting:
    """Read a setting saved by :func:`save_setting` (or the ``ctc tune-forcing`` JSON, with freq_hz)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"forced.setting = {str(path)!r}: cannot read it: {exc}") from None
    return ForcingSetting.from_json(data, str(path))


def apply_setting(forcing: Forcing, setting: ForcingSetting) -> None:
    """Phase-lock and set every channel of ``setting``, outputs on."""
    forcing.lock_phases()
    for channel, (vpp, phase) in sorted(setting.channels.items()):
        forcing.set_channel(channel, freq_hz=setting.freq_hz, amplitude_vpp=vpp, phase_deg=phase, output=True)


@dataclass(frozen=True)
class TuneRequest:
    """What a forced run asks of the tuner."""

    target_spin_ratio: float
    amplitude_pa: float
    freq_hz: float
    start: ForcingSetting | None = None
    """A setting to start from (the cold one, or the last view's)."""


class Tuner(Protocol):
    """Tune the forcing now (hot) and leave the result applied; returns the setting reached."""

    def __call__(self, request: TuneRequest) -> ForcingSetting: ...


class NominalTuner:
    """The perfect-rig setting, not measured (see the module docstring)."""

    def __init__(self, rig: RigConfig, forcing: Forcing, vpp_per_pa: float = 1.0 / 400.0) -> None:
        self.rig = rig
        self.forcing = forcing
        self.vpp_per_pa = vpp_per_pa

    def __call__(self, request: TuneRequest) -> ForcingSetting:
        speakers = self.rig.speakers
        vpp = min(request.amplitude_pa * self.vpp_per_pa, self.forcing.amplitude_limit_vpp)
        spin_phase = 90.0 * request.target_spin_ratio
        channels: dict[int, tuple[float, float]] = {}
        for index, (a, b) in enumerate(speakers.pairs):
            base = -spin_phase if index % 2 else 0.0
            channels[speakers.channels[a - 1]] = (vpp, base % 360.0)
            channels[speakers.channels[b - 1]] = (vpp, (base + 180.0) % 360.0)
        setting = ForcingSetting(request.freq_hz, channels, source="nominal (not measured)")
        apply_setting(self.forcing, setting)
        log.warning(
            "forcing: nominal setting applied without measuring the spin ratio (no closed-loop tuner)"
        )
        return setting
