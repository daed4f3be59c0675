"""``run_phantom_study``: run the enabled studies and write the CSVs, plots, slices and report."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ctc.studies.phantom_study.config import StudyConfig
from ctc.studies.phantom_study.outputs import write_outputs
from ctc.studies.phantom_study.report import write_report
from ctc.studies.phantom_study.runner import StudyResults, run_studies
from ctc.studies.phantom_study.trends import Trend, all_trends


@dataclass
class StudyRun:
    results: StudyResults
    trends: list[Trend]
    files: list[Path]


def run_phantom_study(
    config: StudyConfig, out_dir: str | Path, preset: str = "full", progress: bool = True
) -> StudyRun:
    """Run every enabled study of ``config`` and write its files into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = run_studies(config, out, progress=progress)
    files = write_outputs(results, out)
    files.append(write_report(results, out, preset, files))
    return StudyRun(results, all_trends(results.rows), files)
