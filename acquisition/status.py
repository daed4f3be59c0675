"""Which views and runs of a campaign are complete, partial, aborted or missing."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from acquisition.plan import CampaignPlan
from ctc.layout import CampaignLayout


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


def campaign_status(plan: CampaignPlan, root: str | Path) -> list[ViewStatus]:
    """State of every planned run, view by view, in plan order."""
    layout = CampaignLayout(Path(root))
    return [
        ViewStatus(
            view.angle_deg,
            {kind: layout.run_state(plan.run_view_angle_deg(view, kind), kind) for kind in plan.runs_of(view)},
            frozenset(k for k in plan.runs_of(view) if plan.run_view_angle_deg(view, k) is None),
        )
        for view in plan.views
    ]


def pending_runs(status: list[ViewStatus]) -> list[tuple[float, str]]:
    """(angle, kind) of every run still to record: missing, partial or aborted, in order (resume).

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
