"""The devices an acquisition drives, as interfaces, and the campaign log of every command and reply.

:class:`RigDevices` holds one object per capability (MFCs, the fuel solenoid's heartbeat, forcing,
pressure DAQ, camera, an optional flame sensor); each is an interface (a structural Protocol), so the
sequencer cannot tell a simulated device from a real one. The command-line layer opens them from the
rig config (``ctc/rig_session.py``).

:class:`Logged` wraps any device so that each method call and its reply (or error) goes to the
``ctc.devices`` logger, which the campaign runner writes to ``campaign.log``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from instruments.protocols import MFC, Camera, FlameSensor, Forcing, PressureDaq, Solenoid

device_log = logging.getLogger("ctc.devices")


def _short(value: Any, limit: int = 200) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class Logged:
    """A transparent proxy that logs every method call of ``target`` with its reply.

    Attributes that are not callables pass through unchanged; ``target`` stays reachable as
    ``.target`` (for ``isinstance`` checks against concrete classes, which the sequencer never needs).
    """

    def __init__(self, target: Any, name: str, quiet: frozenset[str] = frozenset()) -> None:
        object.__setattr__(self, "target", target)
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_quiet", quiet)

    def __getattr__(self, attr: str) -> Any:
        value = getattr(self.target, attr)
        if not callable(value) or attr.startswith("_"):
            return value
        name, quiet = self._name, attr in self._quiet

        def call(*args: Any, **kwargs: Any) -> Any:
            shown = ", ".join([*(_short(a) for a in args), *(f"{k}={_short(v)}" for k, v in kwargs.items())])
            try:
                result = value(*args, **kwargs)
            except BaseException as exc:
                device_log.warning("%s.%s(%s) -> %s: %s", name, attr, shown, type(exc).__name__, exc)
                raise
            level = logging.DEBUG if quiet else logging.INFO
            device_log.log(level, "%s.%s(%s) -> %s", name, attr, shown, _short(result))
            return result

        return call

    def __setattr__(self, attr: str, value: Any) -> None:
        setattr(self.target, attr, value)


@dataclass
class RigDevices:
    """Everything one acquisition drives; absent devices are ``None``. Whoever opened them closes them."""

    mfcs: Mapping[str, MFC]
    solenoid: Solenoid
    camera: Camera | None = None
    daq: PressureDaq | None = None
    forcing: Forcing | None = None
    flame: FlameSensor | None = None


def logged_devices(devices: RigDevices) -> RigDevices:
    """``devices`` with every device wrapped in :class:`Logged` (MFC polls logged at debug level)."""
    polls = frozenset({"read"})
    return RigDevices(
        mfcs={name: Logged(m, f"mfc.{name}", polls) for name, m in devices.mfcs.items()},
        solenoid=devices.solenoid,
        camera=Logged(devices.camera, "camera", frozenset({"status"})) if devices.camera else None,
        daq=Logged(devices.daq, "daq", frozenset({"read"})) if devices.daq else None,
        forcing=Logged(devices.forcing, "fgen") if devices.forcing else None,
        flame=Logged(devices.flame, "flame", frozenset({"flame_lit", "feed"})) if devices.flame else None,
    )
