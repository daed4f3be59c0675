"""``ctc monitor --rig RIG.toml``: the operator's live view of a rig that no other command drives.

It opens the rig's devices (as ``ctc acquire`` would; nothing else may hold their ports meanwhile),
never sends a setpoint, and serves the live view until Ctrl-C, the page's safe stop or ``--duration-s``.
"""

from __future__ import annotations

import argparse
import sys
import threading

from ctc.cli.arguments import positive_float
from ctc.cli.common import add_rig_options, resolve_rig
from ctc.cli.live_options import add_live_options, live_view


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("monitor", help="serve the live view of a rig nothing else drives")
    add_rig_options(parser)
    add_live_options(parser, always=True)
    parser.add_argument(
        "--period-s", type=positive_float, default=0.5, help="polling period, s (default 0.5)"
    )
    parser.add_argument(
        "--duration-s", type=positive_float, default=None, help="stop after this many real seconds"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ctc.live.watch import watch_rig
    from ctc.live_endpoints import rig_clock
    from ctc.rig_session import rig_devices

    rig = resolve_rig(args)
    clock = rig_clock(rig)
    stop = threading.Event()
    with live_view(args, rig, f"monitor {rig.name}") as feed, rig_devices(rig, clock) as (live, devices):
        assert feed is not None  # the monitor always serves the view
        timer = threading.Timer(args.duration_s, stop.set) if args.duration_s else None
        if timer is not None:
            timer.daemon = True
            timer.start()
        try:
            watch_rig(live, devices, feed, clock, stop, args.period_s)
        except KeyboardInterrupt:
            print("ctc monitor: stopped", file=sys.stderr)
        finally:
            if timer is not None:
                timer.cancel()
    return 0
