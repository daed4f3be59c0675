"""``ctc fgen``: set one channel of the TGA1244 or turn every output off.

``ctc fgen --resource RESOURCE set --channel N [--freq-hz F] [--amplitude-vpp A] [--phase-deg P]
[--on|--off]`` and ``ctc fgen --resource RESOURCE off``; ``off`` reads every output back and exits 1
unless all four answer OFF (a silent or wrong unit is never reported as safe). ``--rig RIG.toml`` or
``--sim`` supply the limits and link settings (without them the defaults of ``fgen`` apply, and ``--resource`` is needed).
A resource ``sim://tga1244`` (the ``--sim`` rig's) starts the emulator in this process.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
from collections.abc import Iterator
from dataclasses import asdict

from ctc.cli.arguments import finite_float, non_negative_float, positive_float
from ctc.cli.common import add_rig_options, print_json, resolve_rig
from foundation.config.forcing import Fgen
from foundation.errors import ConfigError
from instruments.tga1244 import TGA1244

log = logging.getLogger(__name__)

SIM_SCHEME = "sim://"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("fgen", help="set a channel of the TGA1244 function generator, or all off")
    parser.add_argument(
        "--resource",
        metavar="RESOURCE",
        help="VISA resource, e.g. ASRL/dev/ttyUSB1::INSTR (default: the rig's fgen.resource)",
    )
    add_rig_options(parser, required=False)
    actions = parser.add_subparsers(dest="fgen_action", metavar="ACTION", required=True)
    set_parser = actions.add_parser("set", help="change settings of one channel (limits checked first)")
    set_parser.add_argument("--channel", type=int, required=True, choices=(1, 2, 3, 4))
    set_parser.add_argument("--freq-hz", type=positive_float, help="frequency, Hz")
    set_parser.add_argument(
        "--amplitude-vpp", type=non_negative_float, help="real Vpp at the amplifier input"
    )
    set_parser.add_argument("--phase-deg", type=finite_float, help="relative to channel 1 when phase-locked")
    set_parser.add_argument("--lock", action="store_true", help="lock channels 2-4 to channel 1 first")
    output = set_parser.add_mutually_exclusive_group()
    output.add_argument("--on", dest="output", action="store_const", const=True, help="output on")
    output.add_argument("--off", dest="output", action="store_const", const=False, help="output off")
    set_parser.set_defaults(func=run_set, output=None)
    off = actions.add_parser("off", help="turn every output off")
    off.set_defaults(func=run_off)


def _fgen_config(args: argparse.Namespace) -> Fgen:
    if getattr(args, "rig", None) is not None or getattr(args, "sim", False):
        return resolve_rig(args).fgen
    if not args.resource:
        raise ConfigError(
            "ctc fgen: give --resource RESOURCE, or --rig RIG.toml / --sim for the rig's fgen.resource"
        )
    return Fgen()


@contextlib.contextmanager
def _resource(fgen: Fgen, name: str) -> Iterator[tuple[str, object | None]]:
    """The VISA resource name to open; for ``sim://...`` an emulator runs for the command's duration."""
    if not name.startswith(SIM_SCHEME):
        yield name, None
        return
    from sim.tga1244 import TGA1244Emulator

    with TGA1244Emulator.from_config(fgen) as emulator:
        yield emulator.resource_name, emulator


def run_set(args: argparse.Namespace) -> int:
    fgen = _fgen_config(args)
    name = args.resource or fgen.resource
    with _resource(fgen, name) as (resource, emulator), TGA1244.open(fgen, resource) as device:
        if args.lock:
            device.lock_phases()
        device.set_channel(
            args.channel,
            freq_hz=args.freq_hz,
            amplitude_vpp=args.amplitude_vpp,
            phase_deg=args.phase_deg,
            output=args.output,
        )
        result = {
            "resource": name,
            "identity": device.report.identity,
            "verified": device.verified,
            "amplitude_limit_vpp": device.amplitude_limit_vpp,
            "channel": args.channel,
            "setting": asdict(device.setting(args.channel)),
        }
        if emulator is not None:
            result["simulated_output"] = asdict(emulator.outputs()[args.channel])
    print_json(result)
    return 0


def run_off(args: argparse.Namespace) -> int:
    fgen = _fgen_config(args)
    name = args.resource or fgen.resource
    with _resource(fgen, name) as (resource, _), TGA1244.open(fgen, resource, configure=False) as device:
        device.outputs_off()
        confirmed = device.confirm_outputs_off()
    print_json({"resource": name, "outputs": "off", "confirmed": confirmed})
    if not confirmed:
        log.error("fgen off: %s did not confirm every output off: treat the forcing as ON", name)
        print(
            f"ctc: error: {name}: OUTPUT? did not answer OFF on every channel; the outputs may still be on",
            file=sys.stderr,
        )
        return 1
    return 0
