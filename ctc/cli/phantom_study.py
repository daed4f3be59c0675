"""``ctc phantom-study``: the thesis's phantom study (chapter 3) and the asymmetric studies beyond it."""

from __future__ import annotations

import argparse
from pathlib import Path

from ctc.cli.arguments import existing_file, non_negative_int, output_dir
from ctc.cli.common import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "phantom-study",
        help="size a camera layout on phantoms: Q against views, errors and algorithms",
        description="Run the phantom study and write one CSV per study, PNG plots and slices, and report.md.",
    )
    parser.add_argument(
        "--config", type=existing_file, metavar="study.toml", help="study task file (default: the full study)"
    )
    parser.add_argument(
        "--out",
        type=output_dir,
        default=Path("phantom-study"),
        metavar="DIR",
        help="output directory (default: ./phantom-study)",
    )
    preset = parser.add_mutually_exclusive_group()
    preset.add_argument(
        "--smoke", action="store_true", help="a seconds-long run on a coarse grid (for tests)"
    )
    preset.add_argument("--quick", action="store_true", help="a reduced sweep on a coarser grid (minutes)")
    parser.add_argument(
        "--workers",
        type=non_negative_int,
        metavar="N",
        help="worker processes (overrides the config; 0: none)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--check", action="store_true", help="exit 1 when one of the thesis's trends does not hold"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ctc.studies.phantom_study import load_study_config, run_phantom_study

    preset = "smoke" if args.smoke else "quick" if args.quick else "full"
    config = load_study_config(args.config, preset)
    if args.workers is not None:
        config = config.model_copy(update={"workers": args.workers})
    result = run_phantom_study(config, args.out, preset, progress=not args.no_progress)
    failed = [t.name for t in result.trends if not t.holds]
    if args.json:
        print_json(
            {
                "out": str(args.out),
                "preset": preset,
                "wall_s": result.results.wall_s,
                "trends": [{"name": t.name, "holds": t.holds, "detail": t.detail} for t in result.trends],
                "files": [p.name for p in result.files],
            }
        )
    else:
        print(f"phantom study ({preset}) written to {args.out}/ in {result.results.wall_s['total']:.0f} s")
        for t in result.trends:
            print(f"  [{'ok' if t.holds else 'NO'}] {t.name}: {t.detail}")
        print(f"  report: {args.out / 'report.md'}")
    return 1 if (args.check and failed) else 0
