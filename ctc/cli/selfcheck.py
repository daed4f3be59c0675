"""``ctc selfcheck``: a short check of the rig config and the package machinery."""

from __future__ import annotations

import argparse

from ctc.cli.common import add_rig_options, print_json, resolve_rig
from ctc.selfcheck import as_dict, run_selfcheck


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("selfcheck", help="check the rig config and the package machinery")
    add_rig_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rig = resolve_rig(args)
    summary = as_dict(run_selfcheck(rig))
    print_json({"rig": rig.name, "simulated": rig.is_simulated, **summary})
    return 0 if summary["ok"] else 1
