"""``ctc mfc``: read, set or change the gas of one Alicat MFC; prints one JSON object.

Endpoints: ``--port PORT --unit A [--baud 19200]`` (ASCII serial), ``--modbus HOST:PORT --device-id N``,
or ``--name NAME`` with ``--rig``/``--sim`` (the unit as the rig config describes it). ``set`` and ``gas``
carry the interlocks (:mod:`ctc.cli.mfc_guard`): with a rig, the unit is identified by where it really
is (the real path of the port and the unit ID; the Modbus host's addresses, port and device ID) and
matched to its config entry, so that whatever the spelling a fuel setpoint is refused unless enough air
flows, an air setpoint that would leave flowing fuel below the flashback margin is refused, and a unit's
gas stays its role's. A unit the rig does not list is refused; without a rig file ``set`` and ``gas``
need ``--no-rig``, which prints what is not checked.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path

from ctc.cli import mfc_guard
from ctc.cli.arguments import (
    baud_rate,
    host_port,
    modbus_device_id,
    non_negative_float,
    positive_float,
    unit_id,
)
from ctc.cli.common import print_json
from ctc.live_endpoints import live_rig
from foundation.config import RigConfig, default_sim_rig, load_rig
from foundation.config.flow import MFCUnit
from foundation.errors import ConfigError, SafetyError
from instruments.alicat.factory import open_mfc
from instruments.mfc import MFCReading
from instruments.protocols import MFC

log = logging.getLogger(__name__)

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
    parser.add_argument(
        "--device-id", type=modbus_device_id, default=1, help="Modbus device ID 1-247 (default 1)"
    )
    parser.add_argument("--meter", action="store_true", help="the unit is a meter (no setpoint column)")
    parser.add_argument(
        "--timeout-s", type=positive_float, default=0.5, help="reply timeout, s (default 0.5)"
    )
    rig = parser.add_mutually_exclusive_group()
    rig.add_argument(
        "--rig", type=Path, metavar="RIG.toml", help="rig config: identifies the unit, checks air"
    )
    rig.add_argument("--sim", action="store_true", help="the embedded simulated rig (with --name)")
    rig.add_argument(
        "--no-rig", action="store_true", help="set/gas without a rig file: the interlocks are NOT checked"
    )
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
    """The rig's entry for the unit the arguments reach (None when the rig does not list it)."""
    if args.name:
        if args.name not in rig.mfc:
            raise ConfigError(f"--name {args.name!r}: the rig's MFCs are {', '.join(rig.mfc)}")
        return args.name, rig.mfc[args.name]
    if args.port:
        return mfc_guard.identify_serial(rig, args.port, args.unit)
    host, port = _modbus_endpoint(args)
    return mfc_guard.identify_modbus(rig, host, port, args.device_id)


def _modbus_endpoint(args: argparse.Namespace) -> tuple[str, int]:
    host, _, port = args.modbus.rpartition(":")  # checked by arguments.host_port
    return host, int(port)


def _endpoint(args: argparse.Namespace, matched: tuple[str, MFCUnit] | None) -> tuple[str, MFCUnit]:
    if args.name or matched:  # a unit of the rig is opened as the rig describes it (its bus is shared)
        assert matched is not None
        return matched
    template = matched[1].model_dump() if matched else {"role": "air", "gas": "Air", "full_scale_slpm": 1.0}
    if not matched:
        template["controller"] = not args.meter
    if args.port:
        template.update(transport="serial", port=args.port, unit_id=args.unit, baud=args.baud)
    else:
        host, port = _modbus_endpoint(args)
        template.update(transport="modbus_tcp", host=host, tcp_port=port, device_id=args.device_id)
    name = matched[0] if matched else (args.unit if args.port else f"modbus:{args.device_id}")
    return name, MFCUnit.model_validate(template)


def run(args: argparse.Namespace) -> int:
    rig = _rig(args)
    changes = args.mfc_action in ("set", "gas")
    if changes and rig is None and not args.no_rig:
        raise ConfigError(
            f"ctc mfc {args.mfc_action} needs --rig RIG.toml (or --sim) to check the interlocks; "
            "--no-rig changes the unit unchecked"
        )
    with ExitStack() as stack:
        if rig is not None:
            rig = stack.enter_context(live_rig(rig))
        matched = _match(rig, args) if rig is not None else None
        if changes and rig is not None and matched is None:
            raise SafetyError(
                f"ctc mfc {args.mfc_action} refused: the rig file lists no unit at {_where(args)}, so its role "
                "cannot be checked (--no-rig instead of --rig changes it unchecked)"
            )
        if changes and rig is None:
            log.info("%s", mfc_guard.NOT_CHECKED_WITHOUT_RIG)
            print(f"ctc: warning: {mfc_guard.NOT_CHECKED_WITHOUT_RIG}", file=sys.stderr)
        name, unit = _endpoint(args, matched)
        # a unit the rig does not list has an unknown full scale: the unit itself limits the setpoint
        mfc = open_mfc(
            name,
            unit,
            timeout_s=args.timeout_s,
            full_scale_known=matched is not None,
            kind_known=matched is not None or args.meter,
        )
        stack.callback(mfc.close)
        if args.mfc_action == "set":
            if rig is not None:
                mfc_guard.check_setpoint(rig, name, args.value, _flow_reader(rig, name, mfc, stack))
            mfc.set_flow_slpm(args.value)
        elif args.mfc_action == "gas":
            if rig is not None:
                mfc_guard.check_gas(rig, name, args.gas)
            mfc.set_gas(args.gas)
        print_json(_as_json(mfc.read(), mfc))
    return 0


def _where(args: argparse.Namespace) -> str:
    if args.port:
        return f"{mfc_guard.real_port(args.port)} unit {args.unit}"
    return f"Modbus {args.modbus} device {args.device_id}"


def _flow_reader(rig: RigConfig, own: str, mfc: MFC, stack: ExitStack) -> Callable[[str], float]:
    """Reads the mass flow of any MFC of the rig now (the one already open, or opened for the check)."""

    def read(name: str) -> float:
        if name == own:
            return mfc.read().mass_flow_slpm
        other: MFC = open_mfc(name, rig.mfc[name])
        stack.callback(other.close)
        return other.read().mass_flow_slpm

    return read


def _as_json(reading: MFCReading, mfc: MFC) -> dict:
    data = reading.as_dict()
    data["status"] = sorted(reading.status)
    data["units"] = {
        k: v for k, v in reading.units.items() if k != "totalizer" or reading.totalizer is not None
    }
    return {key: data[key] for key in READING_KEYS}
