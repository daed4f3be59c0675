"""Wall time of the phantom study: ``--quick`` (target under 2 minutes) and the full default (under 15).

Runs each preset through :func:`ctc.studies.phantom_study.run_phantom_study` exactly as
``ctc phantom-study`` does (two worker processes by default) and prints its wall time, the time spent
rendering, the number of cases and whether each of the thesis's trends held, and the CPU time of all
its processes: on a shared machine, CPU time / cores is the wall time the run would take with the
cores to itself.

    python benchmarks/bench_phantom_study.py [--presets quick full] [--out /tmp/ctc-phantom-bench]
        [--config study.toml]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ctc.studies.phantom_study import load_study_config, run_phantom_study  # noqa: E402

TARGET_S = {"quick": 120.0, "full": 900.0, "smoke": 30.0}


def _cpu_s() -> float:
    """User + system CPU seconds of this process and its finished children (the pool's workers)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["quick", "full"], choices=sorted(TARGET_S))
    parser.add_argument("--out", type=Path, default=Path("/tmp/ctc-phantom-bench"))
    parser.add_argument("--config", type=Path, help="study file applied on top of each preset")
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}, load average: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    for preset in args.presets:
        config = load_study_config(args.config, preset)
        start = time.perf_counter()
        cpu0 = _cpu_s()
        run = run_phantom_study(config, args.out / preset, preset, progress=False)
        wall = time.perf_counter() - start
        cpu = _cpu_s() - cpu0
        cases = sum(len(rows) for rows in run.results.rows.values())
        verdict = "ok" if wall <= TARGET_S[preset] else "OVER TARGET"
        print(
            f"{preset:>6}: {wall:7.1f} s wall ({run.results.wall_s['render']:.1f} s rendering), {cases} cases, "
            f"{config.workers} workers; target {TARGET_S[preset]:.0f} s: {verdict}"
        )
        print(
            f"        CPU time of all processes {cpu:.0f} s = {cpu / os.cpu_count():.0f} s on {os.cpu_count()} "
            "idle cores"
        )
        for t in run.trends:
            print(f"        [{'ok' if t.holds else 'NO'}] {t.name}: {t.detail}")
    print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
