"""Open every device of a rig for an acquisition: the one place that picks backends and endpoints.

:func:`rig_devices` starts the in-process simulator when the rig's endpoints are ``sim://...``
(``--sim``), opens the MFCs, the solenoid's heartbeat line, the camera, the DAQ, the function
generator and (on a simulated rig) the flame sensor from the live config, and wraps each in the
campaign-log proxy. The acquisition gets interfaces only.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager

from acquisition.devices import RigDevices, logged_devices
from ctc.cli.live import live_rig
from ctc.clock import Clock
from ctc.config import RigConfig
from ctc.errors import ConfigError
from instruments.alicat.factory import open_mfc
from instruments.digital import open_solenoid_line
from instruments.solenoid import FuelSolenoid
from sim.acquisition_devices import register_starters

log = logging.getLogger(__name__)

MFC_TIMEOUT_S = 0.2
"""Wire timeout per MFC poll (real seconds): short, so lost communication is noticed quickly."""
MFC_RETRIES = 1

register_starters()


def _camera(rig: RigConfig, clock: Clock):
    if rig.camera.backend == "sim":
        from instruments.camera.simulated import SimulatedCamera

        return SimulatedCamera.connect(rig.camera.endpoint, clock=clock, timeout_s=CAMERA_LINK_TIMEOUT_S)
    from instruments.camera.photron import PhotronCamera

    return PhotronCamera.open(rig.camera, clock=clock)


def _daq(rig: RigConfig):
    if rig.daq.backend == "nidaqmx":
        from instruments.daq.nidaqmx_backend import NidaqmxDaq

        return NidaqmxDaq(rig.daq.device)
    from instruments.daq.simlink_backend import SimLinkDaq

    host, sep, port = rig.daq.endpoint.rpartition(":")
    if not sep or not port.isdigit():
        raise ConfigError(f"daq.endpoint = {rig.daq.endpoint!r}: backend 'sim' needs a live 'host:port'")
    return SimLinkDaq.connect(host, int(port))


CAMERA_LINK_TIMEOUT_S = 60.0
"""Real seconds the simulated camera's link waits for a chunk of rendered frames."""


def _release(stack: ExitStack, name: str, close: Callable[[], object]) -> None:
    """Close ``name`` when the stack unwinds; a failure is logged, never hides the error that unwinds it."""

    def release() -> None:
        try:
            close()
        except Exception as exc:
            log.warning("closing %s failed: %s", name, exc)

    stack.callback(release)


def open_devices(rig: RigConfig, clock: Clock, stack: ExitStack) -> RigDevices:
    """Open every device of ``rig`` (live endpoints); each is closed by ``stack``."""
    from instruments.tga1244 import TGA1244

    mfcs = {}
    for name, unit in rig.mfc.items():
        mfcs[name] = open_mfc(name, unit, timeout_s=MFC_TIMEOUT_S, retries=MFC_RETRIES)
        _release(stack, f"mfc.{name}", mfcs[name].close)
    line = open_solenoid_line(rig)
    _release(stack, "line", line.close)
    solenoid = FuelSolenoid(line, rig.solenoid.heartbeat_period_s, clock)
    _release(stack, "solenoid", solenoid.close)
    camera = _camera(rig, clock)
    _release(stack, "camera", camera.close)
    daq = _daq(rig)
    _release(stack, "daq", daq.close)
    forcing = TGA1244.open(rig.fgen)
    _release(stack, "forcing", forcing.close)
    flame = None
    if rig.sim is not None:
        from instruments.flame import SimLinkFlameSensor

        flame = SimLinkFlameSensor.connect(rig.sim.link)
        _release(stack, "flame", flame.close)
    return RigDevices(mfcs=mfcs, solenoid=solenoid, camera=camera, daq=daq, forcing=forcing, flame=flame)


@contextmanager
def rig_devices(rig: RigConfig, clock: Clock) -> Iterator[tuple[RigConfig, RigDevices]]:
    """``(live_rig, devices)`` for the duration of the block (the simulator too, for ``sim://``)."""
    with live_rig(rig, clock) as live, ExitStack() as stack:
        devices = open_devices(live, clock, stack)
        yield live, logged_devices(devices)
