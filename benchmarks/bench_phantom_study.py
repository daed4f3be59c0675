"""Wall time of the phantom study: ``--quick`` (target under 2 minutes) and the full default (under 15).

Runs each preset through :func:`reconstruction.phantom_study.run_phantom_study` exactly as
``ctc phantom-study`` does (two worker processes by default) and prints its wall time, the time spent
rendering, the number of cases and whether each of the thesis's trends held. The machine should be
otherwise idle: the study uses every core.

    python benchmarks/bench_phantom_study.py [--presets quick full] [--out /tmp/ctc-phantom-bench]
        [--config study.toml]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reconstruction.phantom_study import load_study_config, run_phantom_study  # noqa: E402

TARGET_S = {"quick": 120.0, "full": 900.0, "smoke": 30.0}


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
        run = run_phantom_study(config, args.out / preset, preset, progress=False)
        wall = time.perf_counter() - start
        cases = sum(len(rows) for rows in run.results.rows.values())
        verdict = "ok" if wall <= TARGET_S[preset] else "OVER TARGET"
        print(f"{preset:>6}: {wall:7.1f} s wall ({run.results.wall_s['render']:.1f} s rendering), {cases} cases, "
              f"{config.workers} workers; target {TARGET_S[preset]:.0f} s: {verdict}")
        for t in run.trends:
            print(f"        [{'ok' if t.holds else 'NO'}] {t.name}: {t.detail}")
    print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
