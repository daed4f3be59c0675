"""``ctc acquire --config campaign.toml --view-angle-deg -30``: record one view of a campaign.

Also the shared machinery of ``ctc campaign run``: the rig is chosen by ``--rig``/``--sim`` or the
plan's ``rig`` key; the plan is checked against the rig before any device is touched. On a simulated rig
the simulated operator (``sim.operator``) is the hands: it moves the simulated camera and plate as a
prompt asks once the prompt is answered (by you at the console, or with its default under ``--yes``,
which is refused unless every device is simulated).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

from acquisition.campaign_log import campaign_log
from acquisition.plan import CampaignPlan, check_plan_against_rig, load_plan, resolve_rig_path
from acquisition.prompts import ConsolePrompter
from acquisition.protocols import Prompter
from acquisition.sequencer import Acquisition
from ctc.cli.arguments import existing_file, finite_float
from ctc.cli.common import add_rig_options, print_json, resolve_rig
from ctc.cli.live_options import add_live_options, live_view
from ctc.live_endpoints import rig_clock
from ctc.rig_session import rig_devices
from foundation.config import RigConfig, default_sim_rig_path, load_rig
from foundation.config.loader import read_text
from foundation.errors import ConfigError, SafetyError
from foundation.layout import CampaignLayout
from sim.operator import SimulatedOperator


def add_acquire_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``ctc acquire`` and ``ctc campaign run``."""
    parser.add_argument(
        "--config", type=existing_file, required=True, metavar="campaign.toml", help="the campaign plan"
    )
    add_rig_options(parser, required=False)
    parser.add_argument(
        "--yes",
        action="store_true",
        help="unattended: the simulated operator does every prompt (simulated rigs only)",
    )
    parser.add_argument("--overwrite", action="store_true", help="record complete runs again (default: skip)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_live_options(parser)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("acquire", help="record one view of a campaign")
    add_acquire_options(parser)
    parser.add_argument("--view-angle-deg", type=finite_float, required=True, help="the view to record")
    parser.set_defaults(func=run_acquire)


def choose_rig(args: argparse.Namespace, plan: CampaignPlan) -> tuple[RigConfig, str]:
    """The rig and its TOML text: ``--rig``/``--sim``, else the plan's ``rig`` key."""
    if getattr(args, "sim", False) or getattr(args, "rig", None) is not None:
        path = default_sim_rig_path() if args.sim else Path(args.rig)
        return resolve_rig(args), read_text(path, "rig file")
    path = resolve_rig_path(plan, args.config)
    if path is None:
        raise ConfigError(f'{args.config}: the plan names no rig: add rig = "RIG.toml", or use --rig / --sim')
    return load_rig(path), read_text(path, "rig file")


@contextmanager
def acquisition_for(args: argparse.Namespace) -> Iterator[Acquisition]:
    """Plan checked, rig opened, campaign log on: an :class:`Acquisition` ready to record."""
    plan = load_plan(args.config)
    rig, rig_toml = choose_rig(args, plan)
    check_plan_against_rig(plan, rig, str(args.config), args.config.parent)
    if args.yes and not rig.is_simulated:
        raise SafetyError(
            "--yes is refused on a real rig (it has no [sim] table): a hot rig is watched at all times"
        )
    clock = rig_clock(rig)
    layout = CampaignLayout(args.config.parent)
    with ExitStack() as stack:
        stack.enter_context(campaign_log(layout.log_path))
        feed = stack.enter_context(live_view(args, rig, f"campaign {plan.name}"))
        live, devices = stack.enter_context(rig_devices(rig, clock))
        prompter: Prompter = ConsolePrompter()
        if (
            rig.is_simulated
        ):  # the simulated operator's hands do what the prompts ask (answered by --yes or you)
            operator = SimulatedOperator.connect(live.sim.link, None if args.yes else prompter)
            stack.callback(operator.close)
            prompter = operator
        acquisition = Acquisition(
            plan,
            args.config.parent,
            live,
            devices,
            clock,
            prompter,
            rig_toml=rig_toml,
            overwrite=args.overwrite,
            progress=not args.no_progress,
            feed=feed,
        )
        acquisition.check_devices()
        yield acquisition


def run_acquire(args: argparse.Namespace) -> int:
    with acquisition_for(args) as acquisition:
        result = acquisition.run_view(acquisition.view(args.view_angle_deg))
    print_json({"view_angle_deg": result.angle_deg, "runs": result.runs, "skipped": result.skipped,
                "invalid": result.invalid, "set_aside": result.set_aside})  # fmt: skip
    return 1 if result.invalid else 0  # 1: a run was left invalid (a check failed)
