"""The fuel solenoid's heartbeat on the simulated rig, first as the machine is, then with every core busy.

Serves the embedded simulated rig in this process at ``--speed`` (x1: real time), runs ``FuelSolenoid``
on the simulator link for ``--seconds`` real seconds per phase, and prints the worst real time between two
rising edges it wrote, how far beyond the heartbeat period that is, the relay's dropouts, and the loaded
phase's excess against the unloaded one. The margin the rig check requires
(``foundation.config.ceilings.HEARTBEAT_MARGIN_REAL_S``) comes from this excess (docs/safety.md). Not run by
the tests.

    python benchmarks/bench_heartbeat_jitter.py [--speed 1] [--seconds 60]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from benchmarks.cpu_load import busy_cores
from foundation.clock import ScaledClock
from foundation.config import default_sim_rig
from instruments.digital import SimLinkDigitalLine
from instruments.solenoid import FuelSolenoid
from sim.serve import running_sim_rig


def _phase(speed: float, seconds: float) -> tuple[float, int, float]:
    """Worst gap (real s), relay dropouts while the heartbeat ran, load average at the end."""
    clock = ScaledClock(speed)
    with running_sim_rig(default_sim_rig(), clock) as (rig, model):
        line = SimLinkDigitalLine.connect(rig.sim.link, rig.solenoid.line)
        solenoid = FuelSolenoid(line, rig.solenoid.heartbeat_period_s)
        solenoid.open()
        time.sleep(seconds)
        dropouts = model.relay.dropouts
        solenoid.close()
        line.close()
        return solenoid.worst_gap_real_s, dropouts, os.getloadavg()[0]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=1.0, help="simulated seconds per real second (1)")
    parser.add_argument("--seconds", type=float, default=60.0, help="real seconds per phase (60)")
    args = parser.parse_args(argv)
    period_s = default_sim_rig().solenoid.heartbeat_period_s  # real seconds at any clock speed
    print(
        f"heartbeat period {period_s * 1000:.0f} ms of real time (rig clock x{args.speed:g}), {args.seconds:g} s per phase"
    )
    baseline = _phase(args.speed, args.seconds)
    with busy_cores() as busy:
        loaded = _phase(args.speed, args.seconds)
    print(f"{'phase':<28} {'worst gap ms':>12} {'beyond period ms':>17} {'dropouts':>9} {'load':>5}")
    for name, (gap_s, dropouts, load) in (
        ("as the machine is", baseline),
        (f"{busy} busy processes", loaded),
    ):
        print(
            f"{name:<28} {gap_s * 1000:>12.0f} {(gap_s - period_s) * 1000:>17.0f} {dropouts:>9} {load:>5.1f}"
        )
    ratio = (loaded[0] - period_s) / max(baseline[0] - period_s, 1e-6)
    print(f"loaded / baseline excess: {ratio:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
