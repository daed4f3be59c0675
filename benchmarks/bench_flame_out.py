"""How fast a flame-out is answered on the wire-level simulated rig, under whatever load the machine has.

Run by hand: ``python benchmarks/bench_flame_out.py [sittings] [clock_speed]``. Each sitting lights the
flame and injects a flame-out (the three kinds in turn) during the unforced recording; it prints, in
simulated seconds after the flame went out: the trip, the fuel MFC's setpoint zero taken (the fuel shut
off at its valve) and the fuel flow below 1 % of full scale (the valve's time constant), then the worst of
each and its ratio to the 0.5 s limit, with the load average. The baseline of the ratio is the limit the
HAZOP answer sets (``docs/safety.md``), measured in the same simulated seconds.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from sequencer_support import fast_rig, sim_bench, wait_until, write_small_plan  # noqa: E402

from acquisition.plan import load_plan  # noqa: E402
from sim.rig_model import FLAMEOUT_KINDS  # noqa: E402

LIMIT_S = 0.5


def main(sittings: int = 6, clock_speed: float = 4.0) -> None:
    rows = []
    with sim_bench(fast_rig(clock_speed=clock_speed)) as bench:
        model, fuel = bench.model, bench.model.flows["fuel"]
        for i in range(sittings):
            kind = FLAMEOUT_KINDS[i % len(FLAMEOUT_KINDS)]
            folder = Path(tempfile.mkdtemp(prefix="bench_flame_out_"))
            plan = load_plan(write_small_plan(folder, '{angle_deg = 0.0, runs = ["unforced"]}', 100))

            def hook(step, kind=kind):
                if step == "unforced: record":
                    bench.clock.sleep(0.2)
                    model.inject_flameout(kind)

            wait_until(bench, lambda: not model.solenoid_open(), 5.0)
            model.clear_flameout_faults()  # the last sitting's stuck valve or supply cut
            start_s = bench.clock.now()
            acquisition = bench.acquisition(plan, folder, on_step=hook)
            try:
                acquisition.run_view(plan.views[0])
            except Exception:  # the trip is what is measured
                pass
            out_s = next(t for t, lit in model.flame_events if t > start_s and not lit)
            trip_s = acquisition.session.monitor.tripped.time_s
            zero_s = next(t for t, v in fuel.setpoint_log if t >= out_s and v == 0.0)
            low_s = wait_until(bench, lambda: model.fuel_slpm() < 0.01 * fuel.full_scale_slpm, 5.0)
            rows.append((kind, trip_s - out_s, zero_s - out_s, low_s - out_s))
    print(f"clock x{clock_speed:g}, load average {os.getloadavg()[0]:.1f} (2 cores)")
    print(f"{'kind':<18} {'trip s':>8} {'fuel shut s':>12} {'fuel < 1 % s':>13}")
    for kind, trip, zero, low in rows:
        print(f"{kind:<18} {trip:8.3f} {zero:12.3f} {low:13.3f}")
    worst = [max(r[k] for r in rows) for k in (1, 2, 3)]
    print(f"{'worst':<18} {worst[0]:8.3f} {worst[1]:12.3f} {worst[2]:13.3f}")
    print(f"worst fuel shut-off / limit {LIMIT_S} s = {worst[1] / LIMIT_S:.2f}")


if __name__ == "__main__":
    args = sys.argv[1:]
    main(int(args[0]) if args else 6, float(args[1]) if len(args) > 1 else 4.0)
