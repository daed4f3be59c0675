"""``ctc campaign status`` (the state of every planned run) and ``ctc campaign run`` (record every view)."""

from __future__ import annotations

import argparse

from acquisition.plan import load_plan
from acquisition.status import campaign_status, pending_runs, run_problems
from ctc.cli.acquire import acquisition_for, add_acquire_options
from ctc.cli.arguments import existing_file
from ctc.cli.common import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("campaign", help="campaign-wide actions")
    actions = parser.add_subparsers(dest="campaign_action", metavar="ACTION", required=True)
    status = actions.add_parser("status", help="which views and runs are complete, partial or missing")
    status.add_argument(
        "--config", type=existing_file, required=True, metavar="campaign.toml", help="the campaign plan"
    )
    status.add_argument("--json", action="store_true", help="one JSON object instead of a table")
    status.add_argument("--verify", action="store_true",
                        help="verify every complete run's dataset checksums (a failing one is corrupt)")  # fmt: skip
    status.set_defaults(func=run_status)
    run = actions.add_parser("run", help="record every view in order (resume: complete runs are skipped)")
    add_acquire_options(run)
    run.set_defaults(func=run_campaign)


def run_status(args: argparse.Namespace) -> int:
    plan = load_plan(args.config)
    status = campaign_status(plan, args.config.parent, verify=args.verify)
    problems = run_problems(plan, args.config.parent, status)
    if args.json:
        print_json(
            {
                "campaign": plan.name,
                "views": [{"angle_deg": v.angle_deg, "runs": v.runs} for v in status],
                "pending": [{"angle_deg": a, "kind": k} for a, k in pending_runs(status)],
                "problems": problems,
            }
        )
        return 0
    kinds = list(dict.fromkeys(k for v in status for k in v.runs))
    print(f"campaign {plan.name!r} in {args.config.parent.resolve()}")
    print(f"{'view':>8}  " + "  ".join(f"{k:>18}" for k in kinds))
    for v in status:
        cells = "  ".join(f"{v.runs.get(k, '-'):>18}" for k in kinds)
        print(f"{v.angle_deg:>+8.1f}  {cells}")
    for line in problems:
        print(line)
    done = sum(v.complete for v in status)
    checked = " (checksums verified)" if args.verify else ""
    print(f"{done} of {len(status)} views complete{checked}; {len(pending_runs(status))} runs to record")
    return 0


def run_campaign(args: argparse.Namespace) -> int:
    views = []
    with acquisition_for(args) as acquisition:
        for view in acquisition.plan.views:
            result = acquisition.run_view(view)
            views.append({"angle_deg": result.angle_deg, "runs": result.runs, "skipped": result.skipped,
                          "invalid": result.invalid, "set_aside": result.set_aside})  # fmt: skip
    print_json({"campaign": acquisition.plan.name, "views": views})
    return 1 if any(v["invalid"] for v in views) else 0  # 1: a run was left invalid (a check failed)
