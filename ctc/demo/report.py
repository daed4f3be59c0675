"""The demo's report: ``report.md`` with the figures, the tuning log, the spin ratio achieved, the
calibration residuals, the frames per bin and the Q of every reconstruction against the true flame."""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

import h5py
import numpy as np

from acquisition.tuning_plot import plot_tuning
from ctc.demo.run import DemoOutcome
from foundation.layout import view_dir_name
from foundation.run_reader import RunReader


def _rel(path: Path, base: Path) -> str:
    return os.path.relpath(path, base)


def _hot_tunings(campaign_dir: Path) -> list[tuple[str, dict]]:
    rows = []
    for path in sorted((campaign_dir / "tuning").glob("hot_*.h5")):
        with RunReader(path) as run:
            result = run.group_attrs("forcing").get("result_json")
        if result is not None:
            rows.append((path.stem.removeprefix("hot_"), json.loads(result)))
    return sorted(rows, key=lambda row: _angle_of(row[0]))  # by view angle: -60 before +0 before +60


def _angle_of(name: str) -> float:
    """The view angle in a name such as ``+060`` or ``view_-030.0`` (names without one sort last)."""
    found = re.search(r"[+-]?\d+(?:\.\d+)?", name)
    return float(found.group()) if found else math.inf


def measured_spin_ratio(results_path: Path) -> tuple[list[float], list[float]]:
    """(view angles, spin ratio measured by the pipeline's mode analysis in each forced run)."""
    with h5py.File(results_path, "r") as f:
        return list(f["views/angle_deg"][...]), list(f["modes/spin_ratio"][...])


def view_chains(results_path: Path) -> dict[str, dict]:
    """The correction chain of each view used (``/views/preprocess/view_*`` of the results file)."""
    with h5py.File(results_path, "r") as f:
        group = f["views/preprocess"]
        names = [view_dir_name(float(a)) for a in f["views/angle_deg"][...]]
        return {name: json.loads(group[name].attrs["preprocess"]) for name in names}


def _chain_lines(outcome: DemoOutcome) -> list[str]:
    chains = view_chains(outcome.processed.results_path)
    first = next(iter(chains.values()))
    steps = first["frame_steps"] + first["image_steps"]
    lines = [
        "## Image correction",
        "",
        "The simulated camera adds the defects of an intensified camera (dark offset and fixed patterns, "
        "background glow, intensifier gain map and per-pixel non-linearity, hot and dead pixels); each view's "
        "dark and background runs and the campaign's flat run (six gate widths) remove them "
        "(docs/preprocessing.md).",
        "",
        f"Chain: per frame {', '.join(first['frame_steps']) or 'nothing'}; on the bin means "
        f"{', '.join(first['image_steps']) or 'nothing'}.",
        "",
        "| view | steps | bad pixels repaired | dark run | background run | flat run |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, chain in chains.items():
        sources = chain["sources"]
        flat = sources.get("flat", [{}])
        runs = [_rel(Path(sources[k]["path"]), outcome.campaign_dir) if k in sources else "-"
                for k in ("dark", "background")]  # fmt: skip
        flat_run = _rel(Path(flat[0]["path"]), outcome.campaign_dir) if flat and "path" in flat[0] else "-"
        same = (
            "as above"
            if chain["frame_steps"] + chain["image_steps"] == steps
            else ", ".join(chain["frame_steps"] + chain["image_steps"])
        )
        lines.append(
            f"| {name} | {same} | {chain['bad_pixels_repaired']} | {runs[0]} | {runs[1]} | {flat_run} |"
        )
    if outcome.uncorrected is not None:
        raw = outcome.uncorrected[1]
        q_raw = [q for q in raw.q_bins if not math.isnan(q)]
        q = [q for q in outcome.scores.q_bins if not math.isnan(q)]
        lines += ["", "The same campaign processed without the corrections (`[preprocess]` dark, linearity, flat, "
                  "background, hot_pixels = false):", "", "| processing | Q mean volume | Q phase volumes (mean) |",
                  "| --- | --- | --- |",
                  f"| corrected | {outcome.scores.q_mean:.3f} | {np.mean(q):.3f} |",
                  f"| uncorrected | {raw.q_mean:.3f} | {np.mean(q_raw):.3f} |"]  # fmt: skip
    return lines + [""]


def write_report(outcome: DemoOutcome) -> Path:
    """Write ``report.md`` (and the tuning plot) in the demo's output folder; returns its path."""
    out, preset, processed, scores = outcome.out, outcome.preset, outcome.processed, outcome.scores
    cold = outcome.cold_tuning
    plot = plot_tuning({f"cold, target SR {cold.target.spin_ratio:+.2f}": cold}, out / "tuning.png",
                       title="Forcing tuning (cold chamber)")  # fmt: skip
    angles, spin = measured_spin_ratio(processed.results_path)
    mean_sr = float(np.mean(spin))
    target = preset.target_spin_ratio
    q_bins = [q for q in scores.q_bins if not math.isnan(q)]
    lines = [
        f"# CTC demo: simulated campaign ({preset.name})",
        "",
        f"{len(preset.views_deg)} views over {preset.arc_deg:.0f} deg recorded on the simulated rig "
        f"(calibration {preset.calibration_images} images, unforced {preset.unforced_frames} frames at 100 Hz, "
        f"forced {preset.forced_frames} frames at 10 kHz with pressure at 51.2 kHz), processed into "
        f"{preset.phases} phase bins and reconstructed at {preset.voxels_per_mm:g} voxels/mm "
        f"(MART, {preset.iterations} iterations after MFG).",
        "",
        "## Summary",
        "",
        "| quantity | value |",
        "| --- | --- |",
        f"| target spin ratio | {target:+.2f} at {preset.amplitude_pa:g} Pa |",
        f"| spin ratio achieved (mean over the forced runs, measured) | {mean_sr:+.3f} "
        f"({'within' if abs(mean_sr - target) <= 0.05 else 'NOT within'} 0.05 of the target) |",
        f"| views used | {len(processed.views_used_deg)} of {len(preset.views_deg)}, arc {processed.arc_deg:.0f} deg |",
        f"| Q of the mean volume | {scores.q_mean:.3f} |",
        f"| Q of the phase volumes | min {min(q_bins):.3f}, mean {np.mean(q_bins):.3f}, max {max(q_bins):.3f} |",
        "| time | " + ", ".join(f"{k} {v:.0f} s" for k, v in outcome.timings_s.items()) + " |",
        "",
        *_chain_lines(outcome),
        "## Forcing tuning",
        "",
        f"Cold chamber, before the campaign: {'converged' if cold.converged else 'NOT converged'} in "
        f"{cold.iterations} records (probes included): SR {cold.spin_ratio:+.3f}, {cold.amplitude_pa:.0f} Pa "
        f"(target {target:+.2f}, {preset.amplitude_pa:g} Pa).",
        "",
        f"![tuning]({_rel(plot, out)})",
        "",
        "| record | kind | SR | amplitude (Pa) |",
        "| --- | --- | --- | --- |",
    ]
    lines += [
        f"| {s.index + 1} | {s.kind} | {s.spin_ratio:+.3f} | {s.amplitude_pa:.0f} |" for s in cold.steps
    ]
    lines += [
        "",
        "Re-tuned hot before each forced run (the flame changes the chamber's response):",
        "",
        "| view | converged | SR | amplitude (Pa) | records |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, r in _hot_tunings(outcome.campaign_dir):
        lines.append(f"| {name} | {r.get('converged')} | {r.get('spin_ratio', float('nan')):+.3f} | "
                     f"{r.get('amplitude_pa', float('nan')):.0f} | {r.get('iterations')} |")  # fmt: skip
    lines += [
        "",
        "Spin ratio measured in each forced run by the pipeline's mode analysis:",
        "",
        "| view (deg) | SR |",
        "| --- | --- |",
    ]
    lines += [f"| {a:+.0f} | {s:+.3f} |" for a, s in zip(angles, spin, strict=True)]
    lines += [
        "",
        "## Calibration residuals per view",
        "",
        "| view (deg) | dots | RMS (px) | max (px) |",
        "| --- | --- | --- | --- |",
    ]
    with h5py.File(processed.results_path, "r") as f:
        for a in processed.views_used_deg:
            g = f[f"cameras/{view_dir_name(a)}"].attrs
            lines.append(
                f"| {a:+.0f} | {int(g['n_points'])} | {float(g['rms_px']):.3f} | {float(g['max_px']):.3f} |"
            )
    for s in processed.skipped:
        lines.append(f"| {s.angle_deg:+.0f} | not used: {s.reason} | | |")
    n_bins = processed.counts.shape[1]
    lines += [
        "",
        "## Frames per phase bin",
        "",
        "| view (deg) | " + " | ".join(f"{k * 360 / n_bins:.0f}" for k in range(n_bins)) + " |",
        "| --- " * (n_bins + 1) + "|",
    ]
    for a, row in zip(processed.views_used_deg, processed.counts, strict=True):
        lines.append(f"| {a:+.0f} | " + " | ".join(str(int(c)) for c in row) + " |")
    lines.append("| all | " + " | ".join(str(c) for c in scores.frames_per_bin) + " |")
    lines += [
        "",
        "## Reconstruction quality against the simulator's true flame",
        "",
        "Q = sum(Er Et) / sqrt(sum(Er^2) sum(Et^2)); the truth of a bin is the true field averaged over "
        "the frames the pipeline put in it.",
        "",
        "| volume | Q |",
        "| --- | --- |",
        f"| mean | {scores.q_mean:.3f} |",
    ]
    lines += [f"| phase {k * 360 / n_bins:.0f} deg | {q:.3f} |" for k, q in enumerate(scores.q_bins)]
    lines += ["", "## Figures", ""]
    lines += [f"![{p.stem}]({_rel(p, out)})" for p in processed.figures]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return report
