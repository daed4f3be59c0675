"""Open every device of a rig for an acquisition: the one place that picks backends and endpoints.

:func:`rig_devices` starts the in-process simulator when the rig's endpoints are ``sim://...``
(``--sim``), opens the MFCs, the solenoid's heartbeat line, the camera, the DAQ, the function
generator and the flame monitor the rig's ``[flame_monitor]`` names (:func:`open_flame_monitor`) from
the live config, and wraps each in the campaign-log proxy. The acquisition gets interfaces only.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager

from acquisition.devices import RigDevices, logged_devices
from acquisition.pressure_recorder import DaqPressureRecorder
from ctc.live_endpoints import live_rig
from foundation.clock import Clock
from foundation.config import RigConfig
from foundation.errors import ConfigError
from instruments.alicat.factory import open_mfc
from instruments.camera import open_camera
from instruments.daq import open_daq
from instruments.digital import open_solenoid_line
from instruments.kulite import KuliteChain
from instruments.protocols import FlameSensor, PressureDaq
from instruments.solenoid import FuelSolenoid
from instruments.tga1244 import TGA1244

log = logging.getLogger(__name__)

MFC_TIMEOUT_S = 0.2
"""Wire timeout per MFC poll (real seconds): short, so lost communication is noticed quickly."""
MFC_RETRIES = 1


def _release(stack: ExitStack, name: str, close: Callable[[], object]) -> None:
    """Close ``name`` when the stack unwinds; a failure is logged, never hides the error that unwinds it."""

    def release() -> None:
        try:
            close()
        except Exception as exc:
            log.warning("closing %s failed: %s", name, exc)

    stack.callback(release)


def build_forcing_output(rig: RigConfig) -> TGA1244:
    """The TGA1244 on ``rig.fgen.resource`` (a live endpoint), connected, phases locked to the master."""
    device = TGA1244.open(rig.fgen)
    try:
        device.lock_phases()
    except BaseException:
        device.close()
        raise
    return device


def build_pressure_recorder(rig: RigConfig) -> tuple[DaqPressureRecorder, PressureDaq]:
    """The pressure recorder on the rig's DAQ (a live endpoint) and the DAQ to close afterwards."""
    daq = open_daq(rig.daq)
    return DaqPressureRecorder(
        daq, KuliteChain(rig.sensors), rig.daq.sample_rate_hz, range_v=rig.daq.range_v
    ), daq


@contextmanager
def forcing_devices(rig: RigConfig) -> Iterator[tuple[TGA1244, DaqPressureRecorder]]:
    """Generator and recorder of ``rig`` (live endpoints); both released on exit."""
    with ExitStack() as stack:
        output = build_forcing_output(rig)
        stack.callback(output.close)
        recorder, daq = build_pressure_recorder(rig)
        stack.callback(daq.close)
        yield output, recorder


def open_devices(rig: RigConfig, clock: Clock, stack: ExitStack) -> RigDevices:
    """Open every device of ``rig`` (live endpoints); each is closed by ``stack``."""
    mfcs = {}
    for name, unit in rig.mfc.items():
        mfcs[name] = open_mfc(name, unit, timeout_s=MFC_TIMEOUT_S, retries=MFC_RETRIES)
        _release(stack, f"mfc.{name}", mfcs[name].close)
    line = open_solenoid_line(rig)
    _release(stack, "line", line.close)
    solenoid = FuelSolenoid(line, rig.solenoid.heartbeat_period_s)
    _release(stack, "solenoid", solenoid.close)
    camera = open_camera(rig.camera, clock=clock)
    _release(stack, "camera", camera.close)
    daq = open_daq(rig.daq)
    _release(stack, "daq", daq.close)
    forcing = build_forcing_output(rig)  # phases locked to the master channel
    _release(stack, "forcing", forcing.close)
    flame = open_flame_monitor(rig, clock, stack)
    return RigDevices(mfcs=mfcs, solenoid=solenoid, camera=camera, daq=daq, forcing=forcing, flame=flame)


def open_flame_monitor(rig: RigConfig, clock: Clock, stack: ExitStack) -> FlameSensor | None:
    """The flame monitor of ``rig.flame_backend`` (``None`` for ``none``: the operator watches).

    ``sim``: the simulated rig's flame state; ``daq``: the detector on a second DAQ module (with the
    simulated rig's igniter on a simulated rig); ``pressure``: the combustion-noise detector, fed by the
    recording's pressure blocks.
    """
    backend, config = rig.flame_backend, rig.flame_monitor
    igniter = None
    if rig.sim is not None and backend in ("sim", "daq"):
        from instruments.flame import SimLinkFlameSensor

        sim_flame = SimLinkFlameSensor.connect(rig.sim.link)
        _release(stack, "flame", sim_flame.close)
        if backend == "sim":
            return sim_flame
        igniter = sim_flame.ignite
    if backend == "daq":
        from foundation.config.pressure import Daq
        from instruments.flame_daq import DaqFlameSensor

        if config.daq_backend == "sim":
            from instruments.daq.simlink_backend import SimLinkDaq

            host, _, port = config.endpoint.rpartition(":")
            if not host or not port.isdigit():
                raise ConfigError(
                    f"flame_monitor.endpoint = {config.endpoint!r}: a simulated flame DAQ needs a live "
                    "'host:port' (ctc sim serve --write-rig writes one)"
                )
            daq = SimLinkDaq.connect(host, int(port), prefix="flame_daq")
        else:
            daq = open_daq(Daq(backend="nidaqmx", device=config.device))
        _release(stack, "flame detector", daq.close)
        return DaqFlameSensor(
            daq, config.channel, config.threshold_v, config.polarity, samples=config.samples, igniter=igniter
        )
    if backend == "pressure":
        from instruments.flame_acoustic import AcousticFlameDetector

        return AcousticFlameDetector(clock, config.noise_threshold_pa, config.max_age_s)
    return None


@contextmanager
def rig_devices(rig: RigConfig, clock: Clock) -> Iterator[tuple[RigConfig, RigDevices]]:
    """``(live_rig, devices)`` for the duration of the block (the simulator too, for ``sim://``)."""
    with live_rig(rig, clock) as live, ExitStack() as stack:
        devices = open_devices(live, clock, stack)
        yield live, logged_devices(devices)
