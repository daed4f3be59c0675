"""``ctc import-mraw RECORDING.cihx|.cih --out RUN.h5``: import a recording saved by Photron's software."""

from __future__ import annotations

import argparse

from ctc.cli.arguments import existing_file, finite_float, output_file, positive_int
from ctc.cli.common import add_rig_options, print_json, resolve_rig, rig_source
from foundation.errors import ConfigError
from foundation.runfile import RUN_KINDS
from instruments.camera.mraw import import_mraw


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import-mraw",
        help="import a Photron recording (.cihx/.cih + .mraw) into a run file",
        description="Stream a Photron MRAW recording into the run-file format, checking frame count, "
        "image size and bit depth against its header. Prints a JSON summary.",
    )
    parser.add_argument(
        "recording", type=existing_file, metavar="RECORDING.cihx|.cih", help="the recording's header"
    )
    parser.add_argument("--out", type=output_file, required=True, metavar="RUN.h5", help="run file to write")
    parser.add_argument(
        "--view-angle-deg", type=finite_float, default=None, help="camera view angle of the recording"
    )
    parser.add_argument("--kind", choices=RUN_KINDS, default="unforced", help="run kind (default unforced)")
    parser.add_argument(
        "--chunk-frames", type=positive_int, default=256, help="frames read per chunk (default 256)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace a complete run at --out")
    add_rig_options(parser, required=False)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rig_toml = ""
    if args.rig is not None or args.sim:
        rig = resolve_rig(args)
        hinge = rig.camera.hinge
        if (
            args.view_angle_deg is not None
            and not hinge.min_angle_deg <= args.view_angle_deg <= hinge.max_angle_deg
        ):
            raise ConfigError(
                f"--view-angle-deg = {args.view_angle_deg:g} is outside the hinge range "
                f"{hinge.min_angle_deg:g}..{hinge.max_angle_deg:g} deg of {rig.name}"
            )
        rig_toml = rig_source(args).read_text(encoding="utf-8")
    summary = import_mraw(
        args.recording,
        args.out,
        view_angle_deg=args.view_angle_deg,
        kind=args.kind,
        chunk_frames=args.chunk_frames,
        rig_toml=rig_toml,
        overwrite=args.overwrite,
    )
    print_json(summary)
    return 0
