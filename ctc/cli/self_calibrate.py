"""``ctc self-calibrate CAMPAIGN_DIR``: correct the views' cameras from the campaign's mean images."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ctc.cli.arguments import existing_dir, existing_file, non_negative_int, output_file, positive_float
from ctc.cli.common import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "self-calibrate",
        help="volume self-calibration of the views from the mean flame images",
        description="Corrects each view's camera from the disparities between its mean image and the "
        "reprojection of reconstructions that were not pulled towards it, and writes the corrected "
        "cameras, the disparity maps and a summary (self_calibration.h5). Input: a processed "
        "campaign's results file (--results OUT/results.h5; found by itself as CAMPAIGN_DIR/results.h5 "
        "or CAMPAIGN_DIR/processed/results.h5, the default output of `ctc process`), or a "
        "stand-alone input CAMPAIGN_DIR/self_calibration_input.h5 (/views/<k>/mean_image and a "
        "camera JSON attribute per view), which is used first when it exists.",
    )
    p.add_argument("campaign_dir", type=existing_dir, metavar="CAMPAIGN_DIR")
    p.add_argument(
        "--results",
        type=existing_file,
        default=None,
        help="a results.h5 of `ctc process` (mean images, cameras, grid)",
    )
    p.add_argument(
        "--input",
        type=existing_file,
        default=None,
        help="a stand-alone input file (default CAMPAIGN_DIR/self_calibration_input.h5)",
    )
    p.add_argument(
        "--output",
        type=output_file,
        default=None,
        help="result file (default CAMPAIGN_DIR/self_calibration.h5)",
    )
    p.add_argument(
        "--voxels-per-mm",
        type=positive_float,
        default=None,
        help="grid resolution (default: the input file's, else 4; for a results file 4)",
    )
    p.add_argument(
        "--correction-order",
        type=int,
        default=1,
        choices=(0, 1, 2),
        help="0 shift, 1 affine (default), 2 quadratic image correction per view",
    )
    p.add_argument(
        "--max-rounds",
        type=non_negative_int,
        default=12,
        help="at most this many rounds of reconstruct, register and correct (default 12; 0: only "
        "measure the disparities)",
    )
    p.add_argument(
        "--tolerance-px",
        type=positive_float,
        default=None,
        help="shift stage: views below this are left alone (default 0.15)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from reconstruction.grid import Grid
    from reconstruction.self_calibration import io
    from reconstruction.self_calibration.self_calibrate import SelfCalibrationSettings, self_calibrate

    root = args.campaign_dir
    results = args.results
    if results is None and args.input is None and not (root / io.INPUT_NAME).exists():
        results = next(
            (p for p in (root / "results.h5", root / "processed" / "results.h5") if p.exists()), None
        )
    if results is not None:
        images, cameras, grid, _ = io.read_results(results)
        grid = Grid(x_mm=grid.x_mm, y_mm=grid.y_mm, z_mm=grid.z_mm, voxels_per_mm=args.voxels_per_mm or 4)
    else:
        images, cameras, grid = io.read_input(args.input or root / io.INPUT_NAME)
        if grid is None:  # the campaign's reconstruction volume (docs/conventions.md), coarse
            grid = Grid(x_mm=(-20, 20), y_mm=(0, 50), z_mm=(-20, 20), voxels_per_mm=args.voxels_per_mm or 4)
        elif args.voxels_per_mm:
            grid = Grid(x_mm=grid.x_mm, y_mm=grid.y_mm, z_mm=grid.z_mm, voxels_per_mm=args.voxels_per_mm)
    settings = SelfCalibrationSettings(correction_order=args.correction_order, max_rounds=args.max_rounds)
    if args.tolerance_px is not None:
        settings = replace(settings, tolerance_px=args.tolerance_px, tolerance_u_px=args.tolerance_px)

    def report(round_: int, rms_px: list[float]) -> None:  # stdout carries the JSON; progress goes to stderr
        what = f"round {round_}" if round_ else "before correcting"
        print(
            f"self-calibration {what}: disparity RMS mean {np.nanmean(rms_px):.3f} px, "
            f"worst {np.nanmax(rms_px):.3f} px",
            file=sys.stderr,
            flush=True,
        )

    result = self_calibrate(images, cameras, grid, settings, progress=report)
    out = io.write_result(args.output or root / io.RESULT_NAME, result)
    summary = result.summary()
    print_json(
        {
            "output": str(out),
            "rounds": summary["rounds"],
            "stop_reason": summary["stop_reason"],
            "views": [
                {
                    k: v[k]
                    for k in (
                        "view",
                        "disparity_before_px",
                        "disparity_after_px",
                        "disparity_after_uv_px",
                        "change_max_px",
                    )
                }
                for v in summary["views"]
            ],
        }
    )
    return 0
