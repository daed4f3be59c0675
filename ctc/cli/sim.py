"""``ctc sim serve``: run the simulated rig's devices until stopped, for other processes to use."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from ctc.cli.arguments import output_file, positive_float
from ctc.cli.common import print_json
from ctc.config import default_sim_rig, load_rig
from ctc.config.writer import dump_toml


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("sim", help="the simulated rig")
    actions = parser.add_subparsers(dest="sim_action", metavar="ACTION", required=True)
    serve = actions.add_parser("serve", help="serve the simulated devices on ptys and loopback until stopped")
    serve.add_argument(
        "--rig", type=Path, metavar="RIG.toml", help="simulated rig (default: the embedded one)"
    )
    serve.add_argument(
        "--write-rig",
        type=output_file,
        required=True,
        metavar="OUT.toml",
        help="write the rig config with the live endpoints here",
    )
    serve.add_argument("--duration-s", type=positive_float, default=None, help="stop after this many real seconds")
    serve.set_defaults(func=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    from sim.serve import serving

    rig = load_rig(args.rig) if args.rig else default_sim_rig()
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        with serving(rig) as services:
            header = (
                f"Live endpoints of the simulated rig {rig.name!r}, written by `ctc sim serve`.\n"
                "Valid while that process runs."
            )
            args.write_rig.write_text(
                dump_toml(services.rig.model_dump(mode="json", exclude_none=True), header), encoding="utf-8"
            )
            print_json(
                {
                    "rig": str(args.write_rig),
                    "simlink": services.rig.sim.link if services.rig.sim else None,
                    "fgen": services.rig.fgen.resource,
                    "daq": services.rig.daq.endpoint,
                    "camera": services.rig.camera.endpoint,
                    "mfc": {
                        name: unit.port if unit.transport != "modbus_tcp" else f"{unit.host}:{unit.tcp_port}"
                        for name, unit in services.rig.mfc.items()
                    },
                }
            )
            print("ctc sim serve: running; Ctrl-C or SIGTERM stops it", file=sys.stderr, flush=True)
            try:
                stop.wait(args.duration_s)
            except KeyboardInterrupt:
                pass
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0
