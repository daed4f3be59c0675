"""Which views of a campaign can be processed: each needs a complete forced run and calibration run(s).

A run is used only when it is complete, its datasets pass the checksums written when it was closed
(:mod:`foundation.checksums`; a failing one is ``corrupt``) and, for the forced run, its frames carry flame
signal (the validity gate's ``/validity`` record, when the run has one). A view that lacks a usable run
is not an error of the whole campaign: it is reported as a skip with its reason (the pipeline goes on
with the others); a campaign with fewer usable views than ``views.min_views``, or whose usable views
span less than ``views.min_arc_deg``, is an error.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from foundation.checksums import verify_checksums
from foundation.layout import CampaignLayout, view_dir_name
from foundation.run_reader import RunReader
from foundation.runfile import partial_path
from reconstruction.pipeline.config import ViewsSection
from reconstruction.pipeline.errors import PipelineError

log = logging.getLogger(__name__)

CALIBRATION_KINDS = ("calibration", "calibration_repeat")


@dataclass(frozen=True)
class ViewInputs:
    """The run files of one usable view."""

    angle_deg: float
    forced_path: Path
    calibration_paths: tuple[Path, ...]


@dataclass(frozen=True)
class Skip:
    """A view left out, and why."""

    angle_deg: float
    reason: str

    def to_dict(self) -> dict:
        return {"view_angle_deg": self.angle_deg, "reason": self.reason}


def discover_views(
    root: str | Path, views: ViewsSection, camera_file_deg: Sequence[float] = ()
) -> tuple[list[ViewInputs], list[Skip]]:
    """The views of the campaign at ``root`` that have the runs needed, and those skipped with reasons.

    A view in ``camera_file_deg`` (its camera given by a file) needs no calibration run.
    """
    layout = CampaignLayout(Path(root))
    if not layout.root.is_dir():
        raise PipelineError(f"campaign directory {str(root)!r} does not exist")
    found = layout.view_angles_deg()
    skips: list[Skip] = []
    for angle in views.expected_deg or []:
        if not any(abs(angle - a) < 0.05 for a in found):
            skips.append(Skip(angle, f"no folder {view_dir_name(angle)} in the campaign (view missing)"))
    usable: list[ViewInputs] = []
    for angle in found:
        if any(abs(angle - a) < 0.05 for a in views.exclude_deg):
            skips.append(Skip(angle, "excluded by views.exclude_deg"))
            continue
        problem = run_problem(layout, angle, "forced") or flameless(layout.run_path(angle, "forced"))
        if problem:
            skips.append(Skip(angle, problem))
            continue
        problems = {kind: run_problem(layout, angle, kind) for kind in CALIBRATION_KINDS}
        calibrations = tuple(layout.run_path(angle, kind) for kind, p in problems.items() if not p)
        if not calibrations and not any(abs(angle - a) < 0.05 for a in camera_file_deg):
            skips.append(Skip(angle, f"no calibration images ({'; '.join(problems.values())})"))
            continue
        usable.append(ViewInputs(angle, layout.run_path(angle, "forced"), calibrations))
    for skip in skips:
        log.warning("view %+.1f deg skipped: %s", skip.angle_deg, skip.reason)
    return usable, skips


def run_problem(layout: CampaignLayout, angle_deg: float, kind: str) -> str:
    """Why the run ``kind`` of a view cannot be used ("" when it can): not complete (an invalid run's
    reasons), or its checksums fail (corrupt)."""
    state = layout.run_state(angle_deg, kind)
    path = layout.run_path(angle_deg, kind)
    if state == "invalid":
        with RunReader(partial_path(path), allow_partial=True) as run:
            reasons = run.metadata().invalid_reasons
        return f"{kind} run is invalid: {'; '.join(reasons)}"
    if state != "complete":
        return f"{kind} run is {state}"
    corrupt = verify_checksums(path)
    if corrupt:
        return f"{kind} run is corrupt: {'; '.join(corrupt)}"
    return ""


def flameless(path: Path) -> str:
    """ "" unless the run's validity record counts flameless frames (then: how many)."""
    with RunReader(path) as run:
        count = int(run.group_attrs("validity").get("flameless_frames", -1))
        frames = run.frames(required=False).count if count > 0 else 0
    return f"forced run is flameless: {count} of {frames} frames carry no flame signal" if count > 0 else ""
