"""``ctc flows``: the MFC setpoints of an operating point; ``--apply`` sets them.

On a real rig ``--apply`` sets the air only (the fuel waits for the sequencer's start-up procedure,
which opens the solenoid, lights and watches the flame). On a simulated rig it sets the air, waits
until it reads its setpoint, then sets the fuel (which flows once the solenoid is opened).
"""

from __future__ import annotations

import argparse
from contextlib import ExitStack

from acquisition.flows import compute_setpoints, set_air, set_fuel
from ctc.cli.arguments import positive_float, positive_int
from ctc.cli.common import add_rig_options, print_json, resolve_rig
from ctc.live_endpoints import live_rig, rig_clock
from instruments.alicat.factory import open_mfc


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("flows", help="MFC setpoints from bulk velocity and equivalence ratio")
    parser.add_argument(
        "--velocity-m-s", type=positive_float, required=True, help="bulk velocity in the burners, m/s"
    )
    parser.add_argument("--phi", type=positive_float, required=True, help="equivalence ratio")
    parser.add_argument(
        "--open-burners", type=positive_int, default=None, help="open burners (default: the rig's)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--apply", action="store_true", help="set the MFCs (air only on a real rig)")
    add_rig_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rig = resolve_rig(args)
    setpoints = compute_setpoints(rig, args.velocity_m_s, args.phi, args.open_burners)  # refusals first
    result = setpoints.as_dict()
    if args.apply:
        clock = rig_clock(rig)
        with ExitStack() as stack:
            live = stack.enter_context(live_rig(rig, clock))
            mfcs = {}
            for name, unit in live.mfc.items():
                mfcs[name] = open_mfc(name, unit)
                stack.callback(mfcs[name].close)
            result["air_readings_slpm"] = set_air(live, setpoints, mfcs, clock)
            if live.is_simulated:
                set_fuel(live, setpoints, mfcs)
                result["applied"] = "air and fuel"
            else:
                result["applied"] = "air (fuel is set by the start-up procedure)"
            result["readings"] = {name: mfc.read().as_dict() for name, mfc in mfcs.items()}
    if args.json:
        print_json(result)
        return 0
    print(
        f"operating point: {setpoints.velocity_m_s:g} m/s, phi {setpoints.phi:g}, {setpoints.open_burners} "
        f"burners ({setpoints.actual_flow_l_min:.1f} L/min at 20 C)"
    )
    print(f"  {setpoints.fuel:<6} {setpoints.fuel_slpm:8.2f} SLPM")
    print(f"  {'Air':<6} {setpoints.air_slpm:8.2f} SLPM")
    for name, flow in setpoints.mfc_slpm.items():
        print(f"  mfc.{name:<8} {flow:8.2f} SLPM")
    if args.apply:
        print(f"applied: {result['applied']}")
    return 0
