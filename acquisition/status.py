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
        )
        for view in plan.views
    ]


def pending_runs(status: list[ViewStatus]) -> list[tuple[float, str]]:
    """(angle, kind) of every run still to record: missing, partial or aborted, in order (resume)."""
    return [(v.angle_deg, kind) for v in status for kind, state in v.runs.items() if state != "complete"]
