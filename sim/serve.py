"""Start the simulated rig's devices on ptys and loopback ports, and say where they are.

:func:`running_sim_rig` is a context manager that starts every simulated device of a rig config
(the one :class:`sim.rig_model.SimRig` model, the simulator link, the Alicat bus on a pty, the Alicat
Modbus server, the TGA1244 on a pty driving the annulus acoustics, the DAQ and the camera on the
simulator link; ``docs/sim-rig.md``) and yields ``(live_rig, model)``: a copy of the rig config whose ``sim://``
endpoints are replaced by live ones (pty paths, ``127.0.0.1:port``). ``--sim`` on any command and the
tests use it in-process; ``ctc sim serve`` runs it until stopped and writes the live rig to a file, so
other processes can drive the simulated rig as if it were real.

Adding a device: write a starter ``start_x(ctx: ServeContext) -> None`` that starts the emulator for
the config entries whose endpoint starts with ``sim://``, registers its cleanup with
``ctx.stack.callback(...)`` and records the live endpoints with ``ctx.set(path, value)``; then append
it to :data:`STARTERS`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from foundation.clock import Clock, ScaledClock
from foundation.config import RigConfig
from foundation.config.loader import validate
from foundation.simlink import SimLinkServer
from sim.alicat_modbus import AlicatModbusServer, ModbusUnit
from sim.alicat_serial import DIALECTS, AlicatBus, EmulatedUnit
from sim.annulus import AnnulusAcoustics
from sim.camera_server import SimCamera, serve_camera
from sim.daq import SimDaq
from sim.exposure_pulses import exposure_voltage
from sim.flame_camera import CameraStand, FlameFrames, PlateFrames, flame_acoustics
from sim.flame_frames import SyntheticFlameFrames
from sim.rig_model import SimRig
from sim.sensor import SimSensor
from sim.tga1244 import TGA1244Emulator

log = logging.getLogger(__name__)

SIM_SCHEME = "sim://"


def is_sim_endpoint(value: str | None) -> bool:
    """True for an endpoint the in-process simulator serves (``sim://...``)."""
    return bool(value) and str(value).startswith(SIM_SCHEME)


@dataclass
class ServeContext:
    """What a device starter gets: the rig, the model, the simulator link and a cleanup stack."""

    rig: RigConfig
    model: SimRig
    link: SimLinkServer
    stack: ExitStack
    updates: dict[str, Any] = field(default_factory=dict)
    """Live endpoints by dotted config path (``"mfc.air1.port"``)."""
    devices: dict[str, Any] = field(default_factory=dict)
    """The running emulators by name (``"alicat:sim://alicat"``), for tests that inject faults."""

    def set(self, path: str, value: Any) -> None:
        """Record the live value of the config key at dotted ``path``."""
        self.updates[path] = value


def start_simlink_devices(ctx: ServeContext) -> None:
    """The solenoid relay's heartbeat line and the rig-state queries, on the simulator link.

    Methods: ``digital.write {line, level}``, ``solenoid.state -> {open, dropouts, timeout_s}``,
    ``rig.state -> {air_slpm, fuel_slpm, phi, bulk_velocity_m_s, flame_lit, solenoid_open}``,
    ``rig.ignite -> {lit}``, ``rig.flameout {kind, duration_s?, phi?} -> {time_s}`` (flame-out injection:
    ``fuel_interruption``, ``lean_blowout``, ``spontaneous``; :meth:`SimRig.inject_flameout`) and
    ``rig.clear_flameout`` (ends an injected supply cut or stuck fuel valve), ``rig.igniter {works}`` (a
    dead igniter never lights the flame).
    """
    model, line_name = ctx.model, ctx.rig.solenoid.line

    def write(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        if params.get("line") != line_name:
            raise ValueError(f"no digital line {params.get('line')!r}; the simulated rig has {line_name!r}")
        model.write_heartbeat(bool(params["level"]))
        return {"ok": True}, b""

    def solenoid_state(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        with model.lock:
            is_open = model.solenoid_open()
            return {
                "open": is_open,
                "dropouts": model.relay.dropouts,
                "timeout_s": model.relay.timeout_s,
            }, b""

    def rig_state(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        return sim_rig_state(model), b""

    def ignite(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        return {"lit": model.ignite()}, b""

    ctx.link.register("digital.write", write)
    ctx.link.register("solenoid.state", solenoid_state)
    ctx.link.register("rig.state", rig_state)

    def flameout(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        options = {k: float(params[k]) for k in ("duration_s", "phi") if k in params}
        return {"time_s": model.inject_flameout(str(params.get("kind")), **options)}, b""

    def clear_flameout(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        model.clear_flameout_faults()
        return {"ok": True}, b""

    ctx.link.register("rig.ignite", ignite)
    ctx.link.register("rig.flameout", flameout)

    def igniter(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        model.igniter_works = bool(params["works"])
        return {"works": model.igniter_works}, b""

    ctx.link.register("rig.clear_flameout", clear_flameout)
    ctx.link.register("rig.igniter", igniter)


def sim_rig_state(model: SimRig) -> dict[str, Any]:
    """A JSON-ready summary of the simulated rig's physical state now."""
    with model.lock:
        phi = model.phi()
        return {
            "air_slpm": model.air_slpm(),
            "fuel_slpm": model.fuel_slpm(),
            "phi": phi if phi != float("inf") else None,
            "bulk_velocity_m_s": model.bulk_velocity_m_s(),
            "flame_lit": model.flame_lit,
            "solenoid_open": model.solenoid_open(),
        }


def start_alicat_serial(ctx: ServeContext) -> None:
    """One emulated Alicat bus per distinct ``sim://`` serial port; each unit in its dialect."""
    buses: dict[str, list[tuple[str, EmulatedUnit]]] = {}
    dialects = ctx.rig.sim.alicat_firmware if ctx.rig.sim else {}
    for name, unit in ctx.rig.mfc.items():
        if unit.transport == "serial" and is_sim_endpoint(unit.port):
            dialect = DIALECTS[dialects.get(name, unit.firmware if unit.firmware in DIALECTS else "10v20")]
            buses.setdefault(unit.port, []).append((name, EmulatedUnit(unit.unit_id, name, dialect)))
    seed = ctx.rig.sim.seed if ctx.rig.sim else 0
    for index, (port, members) in enumerate(buses.items()):
        bus = AlicatBus(ctx.model, [u for _, u in members], seed=seed + index).start()
        ctx.stack.callback(bus.close)
        ctx.devices[f"alicat:{port}"] = bus
        for name, _ in members:
            ctx.set(f"mfc.{name}.port", bus.port)
        log.info("Alicat bus %s: units %s on %s", port, [u.unit_id for _, u in members], bus.port)


def start_alicat_modbus(ctx: ServeContext) -> None:
    """One Modbus server per distinct ``sim://`` endpoint: TCP on 127.0.0.1 (``modbus_tcp`` units, by
    ``host``) or RTU behind a null-modem pty pair (``modbus_rtu`` units, by ``port``)."""
    servers: dict[tuple[str, str], list[tuple[str, ModbusUnit]]] = {}
    for name, unit in ctx.rig.mfc.items():
        endpoint = unit.host if unit.transport == "modbus_tcp" else unit.port
        if unit.transport.startswith("modbus") and is_sim_endpoint(endpoint):
            key = (unit.transport, str(endpoint))
            servers.setdefault(key, []).append((name, ModbusUnit(unit.device_id, name)))
    for (transport, endpoint), members in servers.items():
        framing = "rtu" if transport == "modbus_rtu" else "tcp"
        server = AlicatModbusServer(ctx.model, [u for _, u in members], framing=framing).start()
        ctx.stack.callback(server.close)
        ctx.devices[f"modbus:{endpoint}"] = server
        for name, _ in members:
            if framing == "rtu":
                ctx.set(f"mfc.{name}.port", server.port)
            else:
                ctx.set(f"mfc.{name}.host", server.address[0])
                ctx.set(f"mfc.{name}.tcp_port", server.address[1])


def start_acoustics(ctx: ServeContext) -> None:
    """The annulus acoustics as ``model.acoustics``, hot while the flame burns, and the default frame
    source ``model.frame_source`` (a synthetic flame following the acoustic phase at the first burner)."""
    model, rig = ctx.model, ctx.rig
    acoustics = AnnulusAcoustics.from_rig(rig)
    model.acoustics, model.chamber_always_hot = acoustics, rig.sim.chamber_hot
    try:
        stand = CameraStand(rig, rig.sim.view_angle_deg)
    except ValueError as exc:
        from foundation.errors import ConfigError

        raise ConfigError(f"sim.view_angle_deg = {rig.sim.view_angle_deg}: {exc}") from exc
    model.camera_stand = stand
    sensor = ctx.devices["sensor"] = SimSensor(rig.sim.camera_defects, rig.sim.seed)
    if rig.sim.frame_source == "flame":
        model.frame_source = FlameFrames(
            rig,
            flame_acoustics(rig, acoustics),
            lambda: model.flame_lit,
            lambda: stand.view_angle_deg,
            lit_at=model.lit_at,
            voxels_per_mm=rig.sim.flame_voxels_per_mm,
            reflection_fraction=rig.sim.flame_reflection_fraction,
            noise=sensor.light_noise,
            seed=rig.sim.seed,
        )
    else:
        model.frame_source = SyntheticFlameFrames(
            acoustics,
            lambda: model.flame_lit,
            lit_at=model.lit_at,
            flame_azimuth_deg=rig.burners.azimuths_deg[0],
            noise=sensor.light_noise,
            seed=rig.sim.seed,
        )
    model.advance()


def start_tga1244(ctx: ServeContext) -> None:
    """The TGA1244 emulator on a pty (pyvisa-py opens it as ``ASRL/dev/pts/N::INSTR``); its channel
    outputs (a locked slave at its master's frequency) drive the speakers of ``model.acoustics``."""
    fgen = ctx.rig.fgen
    if not is_sim_endpoint(fgen.resource):
        return
    emulator = TGA1244Emulator.from_config(fgen).start()
    ctx.stack.callback(emulator.close)
    acoustics: AnnulusAcoustics = ctx.model.acoustics
    emulator.subscribe(acoustics.set_drives)
    acoustics.set_drives(emulator.outputs())
    ctx.devices["tga1244"] = emulator
    ctx.set("fgen.resource", emulator.resource_name)
    log.info("TGA1244 emulator on %s", emulator.resource_name)


def start_camera(ctx: ServeContext) -> None:
    """The simulated camera on the simulator link (``camera.*``), seeing ``model.frame_source``, or the
    calibration plate through the same optics while it is inserted (``model.camera_stand``); nothing
    with the lens capped; the flat-field source's uniform light (``sim.flat_field_counts_per_s`` times
    the intensifier gate) with the diffuser in front. What the sensor records from that light is
    :class:`sim.sensor.SimSensor`'s (the camera defects with ``sim.camera_defects``; calibration-plate
    images are visible light and keep their own noise model).

    Simulator-only methods (the operator's hands; no driver calls them): ``camera.set_view_angle
    {angle_deg}`` and ``camera.view_angle`` (the hinge angle, moved by hand on the rig), ``rig.plate
    {inserted?, origin_mm?, yaw_deg?}`` (insert, remove or move the plate; returns the state),
    ``camera.lens_cap {capped}`` and ``rig.flat_field {on}`` (diffuser and flat-field source).
    """
    config = ctx.rig.camera
    if config.backend != "sim" or not is_sim_endpoint(config.endpoint):
        return
    model, rig = ctx.model, ctx.rig
    stand: CameraStand = model.camera_stand
    sensor: SimSensor = ctx.devices["sensor"]
    plate_frames = PlateFrames(rig, seed=rig.sim.seed)
    camera: SimCamera

    def gate_s() -> float:
        if rig.intensifier.gate_source == "camera_exposure":
            return float(camera.settings["shutter_s"])
        return rig.intensifier.gate_width_us * 1e-6

    def capture(times_s: np.ndarray):
        """What the frames exposed at ``times_s`` see, taken now, at the trigger (plate, lens cap,
        diffuser, view angle; the flame frame by frame as it burned at each exposure): frames downloaded
        later must not see a later scene, as on the real camera."""
        shape, plate, angle = camera.frame_shape, stand.plate, stand.view_angle_deg
        if plate.inserted:
            return lambda first, count: plate_frames(times_s[first : first + count], shape, angle, plate)
        source = model.frame_source
        if stand.lens_capped or source is None:
            return lambda first, count: sensor.dark(count, shape)
        if stand.flat_field:
            level = rig.sim.flat_field_counts_per_s * gate_s()
            return lambda first, count: sensor.uniform(count, shape, level)
        if hasattr(source, "capture"):
            render = source.capture(times_s, shape)
            return lambda first, count: sensor.record(render(first, count))
        frames = sensor.record(source(times_s, shape))  # a plain source: rendered at exposure, held
        return lambda first, count: frames[first : first + count]

    camera = SimCamera(model.clock, seed=rig.sim.seed, capture=capture)
    serve_camera(ctx.link, camera)
    register_camera_stand(ctx.link, stand)
    ctx.devices["camera"] = camera
    ctx.devices["plate_frames"] = plate_frames
    host, port = ctx.link.address
    ctx.set("camera.endpoint", f"tcp://{host}:{port}")


def register_camera_stand(link: SimLinkServer, stand: CameraStand) -> None:
    """``camera.set_view_angle``, ``camera.view_angle`` and ``rig.plate`` on the simulator link."""

    def plate_state() -> dict[str, Any]:
        state = stand.plate
        return {
            "inserted": state.inserted,
            "origin_mm": list(state.placement.origin_mm),
            "yaw_deg": state.placement.yaw_deg,
            "plate": state.plate.name,
        }

    def set_view_angle(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        return {"angle_deg": stand.set_view_angle(float(params["angle_deg"]))}, b""

    def set_plate(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        origin = params.get("origin_mm")
        stand.set_plate(
            params.get("inserted"), None if origin is None else tuple(origin), params.get("yaw_deg")
        )
        return plate_state(), b""

    def lens_cap(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        stand.lens_capped = bool(params["capped"])
        return {"capped": stand.lens_capped}, b""

    def flat_field(params: dict[str, Any], payload: bytes) -> tuple[Any, bytes]:
        stand.flat_field = bool(params["on"])
        return {"on": stand.flat_field}, b""

    link.register("camera.lens_cap", lens_cap)
    link.register("rig.flat_field", flat_field)
    link.register("camera.set_view_angle", set_view_angle)
    link.register("camera.view_angle", lambda p, b: ({"angle_deg": stand.view_angle_deg}, b""))
    link.register("rig.plate", set_plate)


def start_daq(ctx: ServeContext) -> None:
    """The simulated DAQ on the simulator link (``daq.*``).

    Its source: the sensors' bridge voltages from ``model.acoustics`` and, on ``daq.exposure_channel``,
    the simulated camera's exposure pulses. Its digital line writes on ``solenoid.line`` are the fuel
    relay's heartbeat; a counter pulse on ``daq.start_trigger`` triggers the camera when
    ``camera.sync_master = "daq"`` (the counter output is wired to the camera's trigger input and to
    the DAQ's own start trigger); with ``sync_master = "camera"`` the camera's trigger starts the DAQ.
    """
    rig, model = ctx.rig, ctx.model
    if rig.daq.backend != "sim" or not is_sim_endpoint(rig.daq.endpoint):
        return
    acoustics: AnnulusAcoustics = model.acoustics
    camera: SimCamera | None = ctx.devices.get("camera")
    exposure_channel = rig.daq.exposure_channel

    def source(t_s: np.ndarray) -> dict[str, np.ndarray]:
        model.advance()
        values = acoustics.volts_by_channel(t_s)
        if camera is not None:
            values[exposure_channel] = exposure_channel_volts(camera, t_s)
        return values

    def on_line(line: str, value: bool, t_s: float) -> None:
        if line == rig.solenoid.line:
            model.write_heartbeat(value)

    def on_pulse(counter: str, terminal: str | None, high_time_s: float, t_s: float) -> None:
        if camera is not None and rig.camera.sync_master == "daq" and terminal == rig.daq.start_trigger:
            camera.trigger(t_s)

    daq = SimDaq.from_config(
        rig.daq, model.clock, source, on_line=on_line, on_pulse=on_pulse, seed=rig.sim.seed
    )
    daq.register(ctx.link, prefix="daq")
    ctx.devices["daq"] = daq
    if camera is not None and rig.camera.sync_master == "camera":
        camera.on_trigger = (
            daq.fire_trigger
        )  # the camera's trigger output is wired to the DAQ's start trigger
    host, port = ctx.link.address
    ctx.set("daq.endpoint", f"{host}:{port}")


def exposure_channel_volts(camera: SimCamera, t_s: np.ndarray) -> np.ndarray:
    """The camera's exposure output (TTL, 5 V while exposing) as the DAQ samples it at times ``t_s``
    (equally spaced input times; each sample the mean over its sample period)."""
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    starts, gate_s = camera.exposures()
    if t.size == 0 or starts.size == 0:
        return np.zeros(np.shape(t_s))
    if t.size == 1:
        inside = (starts <= t[0]) & (t[0] < starts + gate_s)
        return np.full(np.shape(t_s), 5.0 if inside.any() else 0.0)
    rate = (t.size - 1) / (t[-1] - t[0])
    window = (starts + gate_s >= t[0] - 1 / rate) & (starts <= t[-1] + 1 / rate)
    volts = exposure_voltage(starts[window] - t[0], gate_s, sample_rate_hz=rate, n_samples=t.size)
    return volts.reshape(np.shape(t_s))


FLAME_DETECTOR_LIT_V = 4.0
"""What the simulated photodiode's amplifier reads with the flame burning (0.2 V dark), polarity ``high``."""
FLAME_DETECTOR_DARK_V = 0.2


def start_flame_daq(ctx: ServeContext) -> None:
    """A second simulated DAQ module (link methods ``flame_daq.*``) with the flame detector on
    ``flame_monitor.channel``: a photodiode that reads ``FLAME_DETECTOR_LIT_V`` while the flame burns and
    ``FLAME_DETECTOR_DARK_V`` without it (mirrored about their mean for ``polarity = "low"``)."""
    rig, model = ctx.rig, ctx.model
    monitor = rig.flame_monitor
    served = not monitor.endpoint or is_sim_endpoint(monitor.endpoint)
    if rig.flame_backend != "daq" or monitor.daq_backend != "sim" or not served:
        return
    lit_v, dark_v = FLAME_DETECTOR_LIT_V, FLAME_DETECTOR_DARK_V
    if monitor.polarity == "low":
        lit_v, dark_v = dark_v, lit_v

    def source(t_s: np.ndarray) -> dict[str, np.ndarray]:
        return {monitor.channel: np.full(np.shape(t_s), lit_v if model.flame_lit else dark_v)}

    daq = SimDaq(model.clock, source, filter_delay_samples=0.0, noise_v=0.02, seed=rig.sim.seed + 7)
    daq.register(ctx.link, prefix="flame_daq")
    ctx.devices["flame_daq"] = daq
    host, port = ctx.link.address
    ctx.set("flame_monitor.endpoint", f"{host}:{port}")


STARTERS: list[Callable[[ServeContext], None]] = [
    start_simlink_devices,
    start_alicat_serial,
    start_alicat_modbus,
    start_acoustics,
    start_tga1244,
    start_camera,
    start_daq,
    start_flame_daq,
]
"""Device starters run in order by :func:`running_sim_rig`; append new simulated devices here."""


def live_config(rig: RigConfig, updates: dict[str, Any]) -> RigConfig:
    """``rig`` with the values at the dotted paths of ``updates`` replaced, validated again."""
    data = rig.model_dump(mode="json", exclude_none=True)
    for path, value in updates.items():
        node = data
        *parents, last = path.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return validate(RigConfig, data, "<live simulated rig>")


@dataclass
class SimServices:
    """A running simulated rig: its live config, model, link and emulators."""

    rig: RigConfig
    model: SimRig
    link: SimLinkServer
    devices: dict[str, Any]


@contextmanager
def serving(rig: RigConfig, clock: Clock | None = None) -> Iterator[SimServices]:
    """Start every simulated device of ``rig``; stop them all on exit (see :func:`running_sim_rig`)."""
    if rig.sim is None:
        from foundation.errors import ConfigError

        raise ConfigError("this rig has no [sim] table: it is not a simulated rig")
    clock = clock or ScaledClock(rig.sim.clock_speed)
    with ExitStack() as stack:
        model = SimRig(rig, clock)
        link = SimLinkServer().start()
        stack.callback(link.close)
        ctx = ServeContext(rig, model, link, stack)
        for starter in STARTERS:
            starter(ctx)
        host, port = link.address
        if is_sim_endpoint(rig.sim.link):
            ctx.set("sim.link", f"{host}:{port}")
        yield SimServices(live_config(rig, ctx.updates), model, link, ctx.devices)


@contextmanager
def running_sim_rig(rig: RigConfig, clock: Clock | None = None) -> Iterator[tuple[RigConfig, SimRig]]:
    """``with running_sim_rig(rig) as (live_rig, model):`` the simulated rig runs in this process.

    ``clock`` defaults to a :class:`ScaledClock` at the rig's ``sim.clock_speed``.
    """
    with serving(rig, clock) as services:
        yield services.rig, services.model
