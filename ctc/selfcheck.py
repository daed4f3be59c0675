"""A short self-check of a rig configuration and of the package's own machinery.

Each check is a small function returning a :class:`Check`. Later parts of the package add theirs to
:data:`CHECKS` (the simulated devices, the reconstruction kernels, ...).
"""

from __future__ import annotations

import logging
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ctc.selfcheck_flow import check_flow_control
from ctc.selfcheck_forcing import FORCING_CHECKS
from ctc.selfcheck_result import Check
from foundation.clock import ScaledClock
from foundation.config import RigConfig
from foundation.layout import CampaignLayout
from foundation.runfile import RunWriter, inspect_run

log = logging.getLogger(__name__)


def check_config(rig: RigConfig, workdir: Path) -> Check:
    """The rig file validated; summarise what it describes."""
    detail = (
        f"{rig.burners.open_count} open burners, {len(rig.mfc)} MFCs, {len(rig.sensors)} pressure sensors, "
        f"{len(rig.speakers.azimuths_deg)} speakers, camera backend {rig.camera.backend!r}"
    )
    return Check("rig config", True, detail)


def check_clock(rig: RigConfig, workdir: Path) -> Check:
    """A simulated clock runs faster than real time by the configured factor."""
    speed = rig.sim.clock_speed if rig.sim else 1.0
    clock = ScaledClock(speed)
    real0, sim0 = time.monotonic(), clock.now()
    clock.sleep(0.2 * speed)
    real, sim = time.monotonic() - real0, clock.now() - sim0
    ratio = sim / real if real > 0 else float("inf")
    ok = abs(ratio - speed) <= 0.05 * speed
    return Check(
        "clock", ok, f"{sim:.2f} s simulated in {real:.3f} s real (x{ratio:.1f}, configured x{speed:g})"
    )


def check_run_files(rig: RigConfig, workdir: Path) -> Check:
    """A run file round-trips, and an interrupted one is reported partial/aborted."""
    layout = CampaignLayout(workdir / "selfcheck-campaign")
    frames = np.arange(2 * 8 * 10, dtype=np.uint16).reshape(2, 8, 10)
    with RunWriter(layout.run_path(0.0, "dark"), "dark", view_angle_deg=0.0) as run:
        run.create_frames(8, 10, 12)
        run.append_frames(frames, [0.0, 0.01])
    writer = RunWriter(layout.run_path(0.0, "background"), "background", view_angle_deg=0.0)
    runfile_log = logging.getLogger("foundation.runfile")
    previous, runfile_log.disabled = runfile_log.disabled, True  # the abort below is deliberate
    try:
        writer.abort("self-check interruption")
    finally:
        runfile_log.disabled = previous
    states = layout.runs(0.0)
    ok = (
        states == {"background": "aborted", "dark": "complete"}
        and inspect_run(layout.run_path(0.0, "dark")).complete
    )
    return Check("run files", ok, f"states after a complete and an aborted run: {states}")


CHECKS: list[Callable[[RigConfig, Path], Check]] = [
    check_config,
    check_clock,
    check_run_files,
    check_flow_control,
    *FORCING_CHECKS,
]


def run_selfcheck(rig: RigConfig, workdir: Path | None = None) -> list[Check]:
    """Run every check in :data:`CHECKS`; a check that raises is reported as failed, not re-raised."""
    results = []
    with tempfile.TemporaryDirectory(prefix="ctc-selfcheck-") as tmp:
        base = Path(workdir) if workdir is not None else Path(tmp)
        for check in CHECKS:
            try:
                result = check(rig, base)
            except Exception as exc:  # a self-check reports, it does not crash
                log.exception("self-check %s failed", check.__name__)
                result = Check(check.__name__.removeprefix("check_").replace("_", " "), False, repr(exc))
            log.info("self-check %s: %s (%s)", result.name, "ok" if result.ok else "FAILED", result.detail)
            results.append(result)
    return results


def as_dict(results: list[Check]) -> dict[str, object]:
    """JSON-ready summary."""
    return {"ok": all(r.ok for r in results), "checks": [asdict(r) for r in results]}
