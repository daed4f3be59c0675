"""``ctc demo [--out DIR] [--full | --smoke]``: a whole simulated CTC campaign in one command.

It starts the simulated rig with its devices on real endpoints, tunes the forcing, records a campaign
of 13 views over 120 degrees (calibration, dark, background, unforced, forced; one flat run) at reduced
frame counts through a camera with simulated defects, processes it (calibration, image correction,
phase averaging into 12 bins, mean and phase reconstructions at 4 voxels/mm), scores the reconstructions
against the simulator's true flame and writes ``report.md``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ctc.cli.arguments import output_dir
from ctc.demo.preset import PRESETS


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="a whole simulated campaign: record, process, report")
    parser.add_argument(
        "--out", type=output_dir, default=Path("ctc-demo"), help="output folder (default ./ctc-demo)"
    )
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--full", action="store_true",
                      help="the thesis-scale campaign (15 views, full frame counts, 8 voxels/mm; ~160 GB)")  # fmt: skip
    size.add_argument(
        "--smoke",
        action="store_true",
        help="a small campaign (minutes on 2 cores, not seconds; for the tests)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--compare-uncorrected", action="store_true",
                        help="also process the campaign without image correction and report both Q")  # fmt: skip
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ctc.demo.report import write_report
    from ctc.demo.run import check_disk, check_output_folder, run_demo

    preset = PRESETS["full" if args.full else "smoke" if args.smoke else "default"]
    check_output_folder(args.out)  # refusals before the first line of output
    check_disk(preset, args.out)
    print(
        f"ctc demo ({preset.name}): {len(preset.views_deg)} views over {preset.arc_deg:.0f} deg into {args.out}"
    )
    outcome = run_demo(
        preset, args.out, progress=not args.no_progress, compare_uncorrected=args.compare_uncorrected
    )
    report = write_report(outcome)
    q = [x for x in outcome.scores.q_bins if not math.isnan(x)]  # empty bins are NaN
    print(f"Q mean volume {outcome.scores.q_mean:.3f}; phase volumes {min(q):.3f}..{max(q):.3f}")
    if outcome.uncorrected is not None:
        raw = outcome.uncorrected[1]
        q_raw = [x for x in raw.q_bins if not math.isnan(x)]
        print(f"without image correction: Q mean volume {raw.q_mean:.3f}; phase volumes "
              f"{min(q_raw):.3f}..{max(q_raw):.3f}")  # fmt: skip
    print(f"report: {report.resolve()}")
    return 0
