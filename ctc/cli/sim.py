"""``ctc sim serve``: run the simulated rig's devices until stopped, for other processes to use.

``--ready-file PATH`` is written (atomically, the endpoints as JSON with the server's pid) once every
device serves, and removed when the server stops; ``ctc sim wait PATH`` returns as soon as a live
server has written it, so a script starts the server in the background and waits for exactly that.

``ctc sim truth-q CAMPAIGN_DIR`` prints Q of the volumes ``ctc process`` made of a campaign recorded on
the simulated rig (with ``sim.frame_source = "flame"``) against the simulator's truth, regenerated from
the run files (``ctc/sim_truth.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from contextlib import ExitStack
from pathlib import Path

from ctc.cli.arguments import existing_dir, existing_file, output_file, positive_float
from ctc.cli.common import print_json
from ctc.cli.live_options import add_live_options, live_view
from foundation.config import default_sim_rig, load_rig
from foundation.config.writer import dump_toml
from foundation.errors import CtcError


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
    serve.add_argument("--frame-source", choices=("synthetic", "flame"), default=None,
                       help="what the simulated camera sees (overrides sim.frame_source): 'flame' renders the "
                       "3D V-flame through the enclosure, whose truth `ctc sim truth-q` scores against")  # fmt: skip
    serve.add_argument(
        "--duration-s", type=positive_float, default=None, help="stop after this many real seconds"
    )
    serve.add_argument(
        "--ready-file",
        type=output_file,
        default=None,
        metavar="PATH",
        help="write this file once every device serves (removed on exit); see `ctc sim wait`",
    )
    add_live_options(serve)
    serve.set_defaults(func=run_serve)
    wait = actions.add_parser("wait", help="wait until a `ctc sim serve --ready-file PATH` is serving")
    wait.add_argument("ready_file", type=Path, metavar="PATH", help="the --ready-file of `ctc sim serve`")
    wait.add_argument(
        "--timeout-s",
        type=positive_float,
        default=120.0,
        help="give up after this many real seconds (default 120)",
    )
    wait.set_defaults(func=run_wait)
    truth = actions.add_parser(
        "truth-q", help="Q of a processed simulated campaign's mean and phase volumes against the truth"
    )
    truth.add_argument("campaign", type=existing_dir, metavar="CAMPAIGN_DIR", help="the recorded campaign")
    truth.add_argument("--results", type=existing_file, default=None, metavar="RESULTS.h5",
                       help="the results of `ctc process` (default CAMPAIGN_DIR/processed/results.h5)")  # fmt: skip
    truth.set_defaults(func=run_truth_q)


def run_serve(args: argparse.Namespace) -> int:
    from sim.live import ModelSampler
    from sim.serve import serving

    rig = load_rig(args.rig) if args.rig else default_sim_rig()
    if args.frame_source is not None:
        if rig.sim is None:
            raise CtcError(f"--frame-source: {args.rig} is a real rig (no [sim] table)")
        rig.sim.frame_source = args.frame_source
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    ready: Path | None = args.ready_file
    if ready is not None:
        ready.unlink(missing_ok=True)  # a previous server's file never reads as this one's
    try:
        with serving(rig) as services, ExitStack() as stack:
            feed = stack.enter_context(live_view(args, rig, f"simulated rig {rig.name}"))
            if feed is not None:
                stack.enter_context(ModelSampler(feed, services.model))
            header = (
                f"Live endpoints of the simulated rig {rig.name!r}, written by `ctc sim serve`.\n"
                "Valid while that process runs."
            )
            args.write_rig.write_text(
                dump_toml(services.rig.model_dump(mode="json", exclude_none=True), header), encoding="utf-8"
            )
            endpoints = {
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
            print_json(endpoints)
            if ready is not None:
                _write_atomically(ready, json.dumps({**endpoints, "pid": os.getpid()}) + "\n")
            print("ctc sim serve: running; Ctrl-C or SIGTERM stops it", file=sys.stderr, flush=True)
            try:
                stop.wait(args.duration_s)
            except KeyboardInterrupt:
                pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        if ready is not None:
            ready.unlink(missing_ok=True)
    return 0


def _write_atomically(path: Path, text: str) -> None:
    """``path`` appears complete or not at all (a reader never sees half a file)."""
    partial = path.with_name(path.name + ".partial")
    partial.write_text(text, encoding="utf-8")
    os.replace(partial, path)


def _serving_pid(path: Path) -> int | None:
    """The pid in a ready file whose server is alive, else None (no file yet, or a dead server's)."""
    try:
        pid = int(json.loads(path.read_text(encoding="utf-8"))["pid"])
        os.kill(pid, 0)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return pid


def run_wait(args: argparse.Namespace) -> int:
    deadline = time.monotonic() + args.timeout_s
    while (pid := _serving_pid(args.ready_file)) is None:
        if time.monotonic() > deadline:
            raise CtcError(
                f"sim wait: no running `ctc sim serve` wrote {str(args.ready_file)!r} within --timeout-s = "
                f"{args.timeout_s:g} s"
            )
        time.sleep(0.05)
    print(f"ctc sim serve (pid {pid}) is serving: {args.ready_file}", file=sys.stderr)
    return 0


def run_truth_q(args: argparse.Namespace) -> int:
    from ctc.sim_truth import truth_q

    results = args.results or args.campaign / "processed" / "results.h5"
    print_json(truth_q(args.campaign, results))
    return 0
