"""``ctc mfc``: read, set or change the gas of one Alicat MFC; prints one JSON object.

Endpoints: ``--port PORT --unit A [--baud 19200]`` (ASCII serial), ``--modbus HOST:PORT --device-id N``,
or ``--name NAME`` with ``--rig``/``--sim`` (the unit as the rig config describes it). With a rig, the
unit is matched to its config entry (full scale, role) and a fuel setpoint is refused unless enough
air flows.
"""

from __future__ import annotations

import argparse
from contextlib import ExitStack
from pathlib import Path

from ctc.cli.arguments import (
    baud_rate,
    host_port,
    modbus_device_id,
    non_negative_float,
    positive_float,
    unit_id,
)
from ctc.cli.common import print_json
from ctc.cli.live import live_rig
from ctc.config import RigConfig, default_sim_rig, load_rig
from ctc.config.flow import MFCUnit
from ctc.errors import ConfigError
from instruments.alicat.factory import open_mfc
from instruments.mfc import MFC, MFCReading

READING_KEYS = (
    "unit",
    "pressure",
    "temperature",
    "volumetric_flow",
    "mass_flow",
    "setpoint",
    "gas",
    "status",
    "units",
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("mfc", help="read or set one mass flow controller")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial port of the Alicat bus, e.g. /dev/ttyUSB0")
    where.add_argument("--modbus", type=host_port, metavar="HOST:PORT", help="Modbus TCP endpoint")
    where.add_argument("--name", help="MFC name in the rig config (with --rig or --sim)")
    parser.add_argument("--unit", type=unit_id, default="A", help="ASCII unit ID A-Z (default A)")
    parser.add_argument("--baud", type=baud_rate, default=19200, help="serial baud rate (default 19200)")
    parser.add_argument("--device-id", type=modbus_device_id, default=1, help="Modbus device ID 1-247 (default 1)")
    parser.add_argument("--meter", action="store_true", help="the unit is a meter (no setpoint column)")
    parser.add_argument("--timeout-s", type=positive_float, default=0.5, help="reply timeout, s (default 0.5)")
    rig = parser.add_mutually_exclusive_group()
    rig.add_argument(
        "--rig", type=Path, metavar="RIG.toml", help="rig config: identifies the unit, checks air"
    )
    rig.add_argument("--sim", action="store_true", help="the embedded simulated rig (with --name)")
    actions = parser.add_subparsers(dest="mfc_action", metavar="ACTION", required=True)
    actions.add_parser("read", help="poll the unit")
    set_parser = actions.add_parser("set", help="set the mass-flow setpoint, SLPM")
    set_parser.add_argument("value", type=non_negative_float, metavar="VALUE")
    gas_parser = actions.add_parser("gas", help="select the gas by name (C2H4) or Alicat index")
    gas_parser.add_argument("gas", metavar="NAME")
    parser.set_defaults(func=run)


def _rig(args: argparse.Namespace) -> RigConfig | None:
    if args.sim:
        return default_sim_rig()
    if args.rig is not None:
        return load_rig(args.rig)
    if args.name:
        raise ConfigError("--name needs --rig RIG.toml or --sim")
    return None


def _match(rig: RigConfig, args: argparse.Namespace) -> tuple[str, MFCUnit] | None:
    """The rig's entry for the unit the arguments name (None when the rig does not list it)."""
    if args.name:
        if args.name not in rig.mfc:
            raise ConfigError(f"--name {args.name!r}: the rig's MFCs are {', '.join(rig.mfc)}")
        return args.name, rig.mfc[args.name]
    for name, unit in rig.mfc.items():
        if args.port and unit.transport == "serial" and unit.port == args.port and unit.unit_id == args.unit:
            return name, unit
        if (
            args.modbus
            and unit.transport == "modbus_tcp"
            and f"{unit.host}:{unit.tcp_port}" == args.modbus
            and (unit.device_id == args.device_id)
        ):
            return name, unit
    return None


def _endpoint(args: argparse.Namespace, matched: tuple[str, MFCUnit] | None) -> tuple[str, MFCUnit]:
    if args.name:
        assert matched is not None
        return matched
    template = matched[1].model_dump() if matched else {"role": "air", "gas": "Air", "full_scale_slpm": 1.0}
    if not matched:
        template["controller"] = not args.meter
    if args.port:
        template.update(transport="serial", port=args.port, unit_id=args.unit, baud=args.baud)
    else:
        host, _, port = args.modbus.rpartition(":")  # checked by arguments.host_port
        template.update(transport="modbus_tcp", host=host, tcp_port=int(port), device_id=args.device_id)
    name = matched[0] if matched else (args.unit if args.port else f"modbus:{args.device_id}")
    return name, MFCUnit.model_validate(template)


def run(args: argparse.Namespace) -> int:
    rig = _rig(args)
    with ExitStack() as stack:
        if rig is not None:
            rig = stack.enter_context(live_rig(rig))
        matched = _match(rig, args) if rig is not None else None
        name, unit = _endpoint(args, matched)
        # a unit the rig does not list has an unknown full scale: the unit itself limits the setpoint
        mfc = open_mfc(name, unit, timeout_s=args.timeout_s, full_scale_known=matched is not None)
        stack.callback(mfc.close)
        if args.mfc_action == "set":
            if rig is not None and unit.role == "fuel":
                _check_air(rig, args.value, stack)
            mfc.set_flow_slpm(args.value)
        elif args.mfc_action == "gas":
            mfc.set_gas(args.gas)
        print_json(_as_json(mfc.read(), mfc))
    return 0


def _check_air(rig: RigConfig, fuel_slpm: float, stack: ExitStack) -> None:
    from acquisition.flows import check_air_for_fuel

    air = 0.0
    for name, unit in rig.mfc_units("air").items():
        air_mfc: MFC = open_mfc(name, unit)
        stack.callback(air_mfc.close)
        air += air_mfc.read().mass_flow_slpm
    check_air_for_fuel(rig, air, fuel_slpm)


def _as_json(reading: MFCReading, mfc: MFC) -> dict:
    data = reading.as_dict()
    data["status"] = sorted(reading.status)
    data["units"] = {
        k: v for k, v in reading.units.items() if k != "totalizer" or reading.totalizer is not None
    }
    return {key: data[key] for key in READING_KEYS}
