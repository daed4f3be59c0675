"""Which views and runs of a campaign are complete, partial, aborted, invalid, corrupt or missing."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from acquisition.plan import CampaignPlan
from foundation.checksums import verify_checksums
from foundation.layout import CampaignLayout
from foundation.runfile import inspect_run, partial_path


@dataclass(frozen=True)
class ViewStatus:
    """The state of each planned run of one view."""

    angle_deg: float
    runs: dict[str, str]
    campaign_runs: frozenset[str] = frozenset()
    """Kinds filed once for the whole campaign (e.g. the flat), shown under every view that uses them."""

    @property
    def complete(self) -> bool:
        return all(state == "complete" for state in self.runs.values())


def campaign_status(plan: CampaignPlan, root: str | Path, *, verify: bool = False) -> list[ViewStatus]:
    """State of every planned run, view by view, in plan order; ``verify``: complete runs whose dataset
    checksums fail are ``corrupt``."""
    layout = CampaignLayout(Path(root))
    return [
        ViewStatus(
            view.angle_deg,
            {
                kind: layout.run_state(plan.run_view_angle_deg(view, kind), kind, verify=verify)
                for kind in plan.runs_of(view)
            },
            frozenset(k for k in plan.runs_of(view) if plan.run_view_angle_deg(view, k) is None),
        )
        for view in plan.views
    ]


def run_problems(plan: CampaignPlan, root: str | Path, status: list[ViewStatus]) -> list[str]:
    """One line per run that is invalid (its reasons, from the file) or corrupt (the checksum findings)."""
    layout = CampaignLayout(Path(root))
    lines = []
    for view, v in zip(plan.views, status, strict=True):
        for kind, state in v.runs.items():
            final = layout.run_path(plan.run_view_angle_deg(view, kind), kind)
            if state == "invalid":
                reasons = json.loads(str(inspect_run(partial_path(final)).attrs.get("invalid_reasons", "[]")))
                lines.append(f"view {v.angle_deg:+.1f} {kind}: invalid: {'; '.join(reasons)}")
            elif state == "corrupt":
                lines.append(f"view {v.angle_deg:+.1f} {kind}: corrupt: {'; '.join(verify_checksums(final))}")
    return lines


def pending_runs(status: list[ViewStatus]) -> list[tuple[float, str]]:
    """(angle, kind) of every run still to record: missing, partial, aborted, invalid or corrupt, in order
    (resume).

    A campaign-level run is listed once, under the first view that records it.
    """
    pending, seen = [], set()
    for v in status:
        for kind, state in v.runs.items():
            if state == "complete" or kind in seen:
                continue
            if kind in v.campaign_runs:
                seen.add(kind)
            pending.append((v.angle_deg, kind))
    return pending
