"""Start the simulated rig's devices on ptys and loopback ports, and say where they are.

:func:`running_sim_rig` is a context manager that starts every simulated device of a rig config
(the one :class:`sim.rig_model.SimRig` model, the simulator link, the Alicat bus on a pty, the Alicat
Modbus server, ...) and yields ``(live_rig, model)``: a copy of the rig config whose ``sim://``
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

from ctc.clock import Clock, ScaledClock
from ctc.config import RigConfig
from ctc.config.loader import validate
from ctc.simlink import SimLinkServer
from sim.alicat_modbus import AlicatModbusServer, ModbusUnit
from sim.alicat_serial import DIALECTS, AlicatBus, EmulatedUnit
from sim.rig_model import SimRig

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
    ``rig.ignite -> {lit}``.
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
    ctx.link.register("rig.ignite", ignite)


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
    """One Modbus TCP server on 127.0.0.1 per distinct ``sim://`` host of ``modbus_tcp`` units."""
    servers: dict[str, list[tuple[str, ModbusUnit]]] = {}
    for name, unit in ctx.rig.mfc.items():
        if unit.transport == "modbus_tcp" and is_sim_endpoint(unit.host):
            servers.setdefault(unit.host, []).append((name, ModbusUnit(unit.device_id, name)))
    for host, members in servers.items():
        server = AlicatModbusServer(ctx.model, [u for _, u in members]).start()
        ctx.stack.callback(server.close)
        ctx.devices[f"modbus:{host}"] = server
        for name, _ in members:
            ctx.set(f"mfc.{name}.host", server.address[0])
            ctx.set(f"mfc.{name}.tcp_port", server.address[1])


STARTERS: list[Callable[[ServeContext], None]] = [
    start_simlink_devices,
    start_alicat_serial,
    start_alicat_modbus,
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
        from ctc.errors import ConfigError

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
