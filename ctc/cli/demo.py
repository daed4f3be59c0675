"""``ctc demo``: the main job on the embedded simulated rig.

For now it runs the self-check of the simulated rig and writes ``report.md``; it grows into the full
simulated campaign (record, process, report) as the parts land.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ctc.config import default_sim_rig
from ctc.selfcheck import run_selfcheck


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run the main job on the embedded simulated rig")
    parser.add_argument(
        "--out", type=Path, default=Path("ctc-demo"), help="output folder (default ./ctc-demo)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rig = default_sim_rig()
    args.out.mkdir(parents=True, exist_ok=True)
    results = run_selfcheck(rig)
    lines = [f"# ctc demo: {rig.name}", "", "| check | result | detail |", "| --- | --- | --- |"]
    lines += [f"| {r.name} | {'ok' if r.ok else 'FAILED'} | {r.detail} |" for r in results]
    report = args.out / "report.md"
    report.write_text("\n".join(lines) + "\n", encoding="utf-8")
    for r in results:
        print(f"{'ok    ' if r.ok else 'FAILED'} {r.name}: {r.detail}")
    print(f"report: {report.resolve()}")
    return 0 if all(r.ok for r in results) else 1
