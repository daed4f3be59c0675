"""``ctc rig check|show``: validate a rig file, or print the embedded default simulated rig.

``check`` prints, with the summary, the flame monitor in use with the settings its backend reads, and
every ceiling it applied to the safety values (key, the rig's value, the ceiling and its reason; the
flame monitor's are the ``flame_monitor.*`` keys); a rig above any of them is refused before anything is
printed.
"""

from __future__ import annotations

import argparse

from ctc.cli.common import add_rig_options, print_json, resolve_rig, rig_source
from ctc.cli.rig_live import run_live_check
from foundation.config import RigConfig, default_sim_rig_path
from foundation.config.ceilings import applied_ceilings
from foundation.config.reference import markdown_reference


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("rig", help="validate or show a rig configuration")
    actions = parser.add_subparsers(dest="rig_action", metavar="ACTION", required=True)
    check = actions.add_parser("check", help="validate a rig file and print a summary as JSON")
    add_rig_options(check)
    check.add_argument(
        "--live", action="store_true", help="open every device read-only and print what it answered"
    )
    check.set_defaults(func=run_check)
    show = actions.add_parser("show", help="print the embedded default simulated rig (a template)")
    show.set_defaults(func=run_show)
    reference = actions.add_parser("reference", help="print the rig-config reference (Markdown)")
    reference.set_defaults(func=run_reference)


def run_check(args: argparse.Namespace) -> int:
    if args.live:
        return run_live_check(args)
    rig = resolve_rig(args)
    print_json(
        {
            "rig": rig.name,
            "source": str(rig_source(args)),
            "simulated": rig.is_simulated,
            "mfc": {
                name: {"role": u.role, "gas": u.gas, "full_scale_slpm": u.full_scale_slpm}
                for name, u in rig.mfc.items()
            },
            "sensors": [s.name for s in rig.sensors],
            "view_angle_range_deg": [rig.camera.hinge.min_angle_deg, rig.camera.hinge.max_angle_deg],
            "flame_monitor": flame_monitor_summary(rig),
            "ceilings": [ceiling.as_dict() for ceiling in applied_ceilings(rig)],
        }
    )
    return 0


FLAME_SETTINGS = {
    "sim": (),
    "daq": ("channel", "threshold_v", "polarity", "samples", "daq_backend", "device", "endpoint"),
    "pressure": ("noise_threshold_pa", "max_age_s"),
    "none": (),
}
"""The ``[flame_monitor]`` keys each backend reads."""


def flame_monitor_summary(rig: RigConfig) -> dict[str, object]:
    """The flame monitor in use (``auto`` resolved) and the settings its backend reads."""
    backend, config = rig.flame_backend, rig.flame_monitor
    return {
        "backend": backend,
        "configured": config.backend,
        "settings": {key: getattr(config, key) for key in FLAME_SETTINGS[backend]},
    }


def run_show(args: argparse.Namespace) -> int:
    print(default_sim_rig_path().read_text(encoding="utf-8"), end="")
    return 0


def run_reference(args: argparse.Namespace) -> int:
    print(markdown_reference(), end="")
    return 0
