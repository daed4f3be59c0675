"""Forcing tuning on the simulated annulus: success rate, records used, residuals; writes the README plot.

Run from the repository root: ``python benchmarks/forcing_tuning.py [--seeds N] [--plot PNG]``
(default plot: ``docs/img/forcing-tuning.png``).
Each case tunes the default simulated rig (speaker errors up to +-30 % and +-30 deg, drawn from the seed)
to a target spin ratio at 400 Pa, cold and hot, with 0.5 s records at 51.2 kS/s. The seed sweep runs on
the in-process adapters (``sim/forcing_adapters.py``, a ManualClock); the wire-level cases and the plot
run as ``ctc tune-forcing --sim`` does: the TGA1244 driver on the emulator's pty and the DAQ over the
simulator link, in scaled simulated time.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from acquisition.tuning import TuningOptions, TuningTarget, drive_groups, tune_forcing
from acquisition.tuning_plot import plot_tuning
from ctc.live_endpoints import rig_clock
from ctc.rig_session import forcing_devices
from foundation.clock import ManualClock
from foundation.config import default_sim_rig
from sim.forcing_adapters import SimForcingRig
from sim.serve import running_sim_rig

TARGETS = (-1.0, -0.5, 0.0, 0.5, 1.0)


def run_case(seed: int, hot: bool, sr: float, amplitude_pa: float = 400.0):
    rig = default_sim_rig()
    rig.sim.seed = seed
    clock = ManualClock()
    sim = SimForcingRig.from_rig(rig, clock)
    sim.acoustics.hot = hot
    target = TuningTarget(sr, amplitude_pa, 955.0)
    return tune_forcing(sim.output, sim.recorder, drive_groups(rig.speakers), target, clock, TuningOptions())


def wire_case(hot: bool, sr: float, amplitude_pa: float = 400.0, seed: int = 2018):
    """One tuning over the wire-level devices of the served simulated rig (as ``ctc tune-forcing --sim``)."""
    rig = default_sim_rig()
    rig.sim.seed = seed
    rig.sim.chamber_hot = hot
    clock = rig_clock(rig)
    with running_sim_rig(rig, clock) as (live, _), forcing_devices(live) as (output, recorder):
        options = TuningOptions(max_amplitude_vpp=output.amplitude_limit_vpp, leave_on=False)
        target = TuningTarget(sr, amplitude_pa, 955.0)
        return tune_forcing(output, recorder, drive_groups(rig.speakers), target, clock, options)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--plot", type=Path, default=Path("docs/img/forcing-tuning.png"))
    args = parser.parse_args()
    for hot in (False, True):
        start = time.perf_counter()
        results = [run_case(seed, hot, sr) for seed in range(args.seeds) for sr in TARGETS]
        elapsed = time.perf_counter() - start
        records = np.array([r.iterations for r in results])
        sr_err = np.array([abs(r.spin_ratio - r.target.spin_ratio) for r in results])
        amp_err = np.array([abs(r.amplitude_pa / r.target.amplitude_pa - 1.0) for r in results])
        print(
            f"{'hot ' if hot else 'cold'}: {sum(r.converged for r in results)}/{len(results)} converged; "
            f"records mean {records.mean():.2f}, max {records.max()}; "
            f"|SR error| max {sr_err.max():.4f}; |amplitude error| max {100 * amp_err.max():.2f} %; "
            f"{1000 * elapsed / len(results):.0f} ms per tuning"
        )
    unreachable = [run_case(seed, True, 1.0, 1500.0) for seed in range(args.seeds)]
    reached = [r.amplitude_pa for r in unreachable]
    worst_sr = max(abs(r.spin_ratio - 1.0) for r in unreachable)
    print(
        f"hot, SR 1 at 1500 Pa (beyond the 2 Vpp limit): converged {sum(r.converged for r in unreachable)}"
        f"/{len(unreachable)}, amplitude reached {min(reached):.0f}-{max(reached):.0f} Pa, "
        f"|SR error| max {worst_sr:.4f}"
    )
    for hot in (False, True):
        start = time.perf_counter()
        results = [wire_case(hot, sr) for sr in TARGETS]
        elapsed = time.perf_counter() - start
        print(
            f"wire-level, {'hot ' if hot else 'cold'}, seed 2018: "
            + "; ".join(
                f"SR {r.target.spin_ratio:+.1f} -> {r.spin_ratio:+.3f}, {r.amplitude_pa:.0f} Pa, "
                f"{r.iterations} records{'' if r.converged else ' (NOT converged)'}"
                for r in results
            )
            + f"; {elapsed / len(results):.1f} s real per tuning"
        )
    shown = {f"hot, target SR {sr:+.1f}": wire_case(True, sr) for sr in (1.0, 0.5, 0.0, -1.0)}
    title = "TGA1244 + DAQ, simulated rig, hot, 400 Pa"
    print(f"plot: {plot_tuning(shown, args.plot, title=title)}")


if __name__ == "__main__":
    main()
