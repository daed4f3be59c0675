"""The campaign directory layout.

::

    CAMPAIGN/
      campaign.toml              the plan (copied in when the campaign starts)
      campaign.log               every state change, device command and reply
      view_-030.0/               one folder per camera view angle, ``view_{angle:+06.1f}``
        calibration.h5           one run file per run kind (foundation.runfile.RUN_KINDS)
        unforced.h5
        forced.h5.partial        a run being written, or one that crashed / was aborted
      flat.h5                    a campaign-level run (the flat fields: a property of camera and
                                 intensifier, recorded once; ``run_path(None, "flat")``)
      tuning/forcing.h5          forcing-tuning runs
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from foundation.checksums import verify_checksums
from foundation.runfile import PARTIAL_SUFFIX, RUN_KINDS, inspect_run, partial_path, set_aside

_VIEW_RE = re.compile(r"^view_([+-]\d{3}\.\d)$")


def view_dir_name(view_angle_deg: float) -> str:
    """Folder name of a view: ``view_-030.0``, ``view_+000.0``."""
    return f"view_{float(view_angle_deg):+06.1f}"


@dataclass(frozen=True)
class CampaignLayout:
    """Paths inside one campaign directory."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def plan_path(self) -> Path:
        return self.root / "campaign.toml"

    @property
    def log_path(self) -> Path:
        return self.root / "campaign.log"

    @property
    def tuning_dir(self) -> Path:
        return self.root / "tuning"

    def view_dir(self, view_angle_deg: float) -> Path:
        return self.root / view_dir_name(view_angle_deg)

    def run_path(self, view_angle_deg: float | None, kind: str) -> Path:
        """Final path of the run ``kind`` of a view (``None``: of the whole campaign, in its root)."""
        if kind not in RUN_KINDS:
            raise ValueError(f"run kind {kind!r} is not one of {', '.join(RUN_KINDS)}")
        folder = self.root if view_angle_deg is None else self.view_dir(view_angle_deg)
        return folder / f"{kind}.h5"

    def run_state(self, view_angle_deg: float | None, kind: str, *, verify: bool = False) -> str:
        """``complete``, ``partial``, ``aborted``, ``invalid`` or ``missing``; with ``verify``, a complete
        run whose datasets fail their checksums is ``corrupt``."""
        final = self.run_path(view_angle_deg, kind)
        if final.exists():
            status = inspect_run(final).status
            if verify and status == "complete" and verify_checksums(final):
                return "corrupt"
            return status
        partial = partial_path(final)
        if partial.exists():
            return inspect_run(partial).status
        return "missing"

    def set_aside_damaged(self, view_angle_deg: float | None, kind: str) -> list[Path]:
        """Before a run is recorded again: move a corrupt or damaged file at its final name, and an
        invalid one at its ``.partial`` name, aside (never deleted); returns where they went."""
        final = self.run_path(view_angle_deg, kind)
        moved = []
        if final.exists():
            moved.append(set_aside(final, "corrupt" if inspect_run(final).readable else "damaged"))
        partial = partial_path(final)
        if partial.exists() and inspect_run(partial).status == "invalid":
            moved.append(set_aside(partial, "invalid"))
        return moved

    def view_angles_deg(self) -> list[float]:
        """View angles that have a folder, in increasing order."""
        if not self.root.is_dir():
            return []
        angles = []
        for child in self.root.iterdir():
            match = _VIEW_RE.match(child.name)
            if child.is_dir() and match:
                angles.append(float(match.group(1)))
        return sorted(angles)

    def runs(self, view_angle_deg: float) -> dict[str, str]:
        """State of every run kind present in a view's folder."""
        folder = self.view_dir(view_angle_deg)
        states: dict[str, str] = {}
        if folder.is_dir():
            for child in sorted(folder.iterdir()):
                kind = child.name.removesuffix(PARTIAL_SUFFIX).removesuffix(".h5")
                if kind in RUN_KINDS and kind not in states:
                    states[kind] = self.run_state(view_angle_deg, kind)
        return states
