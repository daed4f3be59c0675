"""``process_campaign``: a forced campaign from run files to phase-resolved volumes and figures.

Steps (docs/pipeline.md): find the usable views; calibrate each from its calibration run(s) and drop
the failures; per view (a task) the frame phases, streaming bin means, checksum and mode analysis;
one image scale factor for the whole condition; per piece (a task) the mean volume and every bin's
volume; the results file and the figures. Tasks run on a ``distributed.Client`` when one is given,
otherwise in this process one after the other (the serial path, same functions, same results).
Finished pieces are cached in ``OUT/cache`` and reused when the run is repeated.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from foundation.errors import CtcError
from foundation.layout import view_dir_name
from reconstruction.pipeline import figures
from reconstruction.pipeline.calibration_step import calibrate_views
from reconstruction.pipeline.config import ProcessConfig
from reconstruction.pipeline.disk import needed_bytes
from reconstruction.pipeline.errors import PipelineError
from reconstruction.pipeline.inputs import Skip, discover_views
from reconstruction.pipeline.results import write_results
from reconstruction.pipeline.self_calibration_step import self_calibrate_views, write_to_results
from reconstruction.pipeline.view_average import ViewAverage, average_view
from reconstruction.pipeline.volumes import grid_of, reconstruct_piece, volume_key

log = logging.getLogger(__name__)

RESULTS_NAME = "results.h5"


@dataclass(frozen=True)
class ProcessResult:
    """What ``process_campaign`` produced."""

    results_path: Path
    figures: list[Path]
    views_used_deg: list[float]
    skipped: list[Skip]
    arc_deg: float
    counts: np.ndarray
    """(views, bins) frames per bin."""
    computed: list[str]
    reused: list[str]

    def summary(self) -> dict:
        """JSON-ready summary (the CLI's output)."""
        return {
            "results": str(self.results_path),
            "figures": [str(p) for p in self.figures],
            "views_used_deg": self.views_used_deg,
            "arc_deg": self.arc_deg,
            "skipped": [s.to_dict() for s in self.skipped],
            "frames_per_bin": self.counts.sum(axis=0).tolist(),
            "computed": self.computed,
            "reused": self.reused,
        }


def check_usable_views(angles_deg: list[float], skipped: list[Skip], config: ProcessConfig) -> float:
    """Refuse fewer usable views than ``views.min_views`` or an arc below ``views.min_arc_deg``, naming
    every view left out and why; returns the arc (deg)."""
    reasons = "; ".join(f"{s.angle_deg:+.1f} deg: {s.reason}" for s in skipped) or "no view skipped"
    if len(angles_deg) < config.views.min_views:
        raise PipelineError(
            f"{len(angles_deg)} usable views, views.min_views = {config.views.min_views}: {reasons}"
        )
    arc = float(max(angles_deg) - min(angles_deg))
    if arc < config.views.min_arc_deg:
        raise PipelineError(f"usable views {sorted(angles_deg)} span {arc:g} deg, views.min_arc_deg = "
                            f"{config.views.min_arc_deg:g}: {reasons}")  # fmt: skip
    return arc


def _run_tasks(client: Any, fn: Callable, calls: Sequence[tuple]) -> list[Any]:
    """``fn(*args)`` for every call, on ``client`` or serially; a CtcError is returned, not raised."""
    results: list[Any] = []
    if client is None:
        for args in calls:
            try:
                results.append(fn(*args))
            except CtcError as exc:
                results.append(exc)
        return results
    futures = [client.submit(fn, *args, pure=False) for args in calls]
    for future in futures:
        try:
            results.append(future.result())
        except CtcError as exc:
            results.append(exc)
    return results


def process_campaign(
    campaign_dir: str | Path,
    out_dir: str | Path,
    config: ProcessConfig | None = None,
    client: Any = None,
    on_disk_estimate: Callable[[int, int], None] | None = None,
) -> ProcessResult:
    """Process the forced campaign at ``campaign_dir`` into ``out_dir`` (results.h5, figures, cache).

    ``on_disk_estimate(needed_bytes, free_bytes)`` is told the disk the processing will need before it
    starts (``reconstruction.pipeline.disk``)."""
    config = config or ProcessConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cache_dir = out / "cache"
    toml = config.to_toml()
    views, skipped = discover_views(
        campaign_dir, config.views, [f.view_angle_deg for f in config.calibration.camera_files]
    )
    if on_disk_estimate is not None:
        on_disk_estimate(needed_bytes([v.forced_path for v in views], config), shutil.disk_usage(out).free)
    cameras, dropped = calibrate_views(views, config.calibration)
    skipped += dropped
    check_usable_views([c.angle_deg for c in cameras], skipped, config)  # before the frames are read
    by_angle = {c.angle_deg: c for c in cameras}
    todo = [v for v in views if v.angle_deg in by_angle]
    results = _run_tasks(client, average_view,
                         [(v.angle_deg, str(v.forced_path), toml, str(cache_dir)) for v in todo])  # fmt: skip
    averages: list[ViewAverage] = []
    for view, result in zip(todo, results, strict=True):
        if isinstance(result, CtcError):
            skipped.append(Skip(view.angle_deg, str(result)))
        elif tuple(result.raw_shape) != by_angle[view.angle_deg].image_shape:
            skipped.append(Skip(view.angle_deg, f"forced frames {tuple(result.raw_shape)} differ in size from the "
                                f"calibration images {by_angle[view.angle_deg].image_shape}"))  # fmt: skip
        else:
            averages.append(result)
    arc = check_usable_views([a.angle_deg for a in averages], skipped, config)
    for s in skipped:
        log.warning("view %+.1f deg not used: %s", s.angle_deg, s.reason)
    # each view's camera matched to its corrected (cropped) images
    used = [
        replace(by_angle[a.angle_deg], camera=a.view_camera(by_angle[a.angle_deg].camera)) for a in averages
    ]
    reused = [f"average {view_dir_name(a.angle_deg)}" for a in averages if a.reused]
    computed = [f"average {view_dir_name(a.angle_deg)}" for a in averages if not a.reused]

    # one scale factor for every view and phase of the condition (thesis: largest count 100)
    peak = max(float(np.nanmax(np.r_[a.mean.ravel(), a.bin_means.ravel()])) for a in averages)
    image_scale = config.scaling.images_max / peak if config.scaling.images_max > 0 else 1.0

    n_bins = averages[0].bin_means.shape[0]
    nodal = config.phase.nodal_bins
    labels = [f"phase {k // nodal * 360 / config.phase.bins:.0f} deg" + (f", nodal {k % nodal}" if nodal > 1 else "")
              for k in range(n_bins)]  # fmt: skip
    used, self_calibration = self_calibrate_views(used, averages, image_scale, config, cache_dir)
    cam_dicts = [c.camera.to_dict() for c in used]
    pieces = [("mean", [a.mean * image_scale for a in averages])]
    empty = []
    for k in range(n_bins):
        missing = [a.angle_deg for a in averages if a.counts[k] == 0]
        if missing:
            empty.append(k)
            log.warning("bin %d (%s) not reconstructed: no frames in views %s", k, labels[k], missing)
            continue
        pieces.append((f"bin{k:02d}", [a.bin_means[k] * image_scale for a in averages]))
    masks, image_keys = [a.mask for a in averages], [a.image_key for a in averages]
    calls = []
    for label, images in pieces:
        key = volume_key(label, image_keys, cam_dicts, image_scale, config)
        calls.append((label, images, cam_dicts, toml, str(cache_dir / f"volume_{label}-{key}.h5"), masks))
    volumes = _run_tasks(client, reconstruct_piece, calls)
    for (label, _), result in zip(pieces, volumes, strict=True):
        if isinstance(result, CtcError):
            raise PipelineError(f"reconstruction of {label} failed: {result}")
        (reused if result[1] else computed).append(f"volume {label}")
    grid = grid_of(config)
    mean = volumes[0][0]
    bins = np.full((n_bins, *grid.shape), np.nan, dtype=np.float32)
    for (label, _), (volume, _) in zip(pieces[1:], volumes[1:], strict=True):
        bins[int(label[3:])] = volume
    volume_scale = 1.0
    if config.reconstruction.scale_volumes_to > 0:
        volume_scale = config.reconstruction.scale_volumes_to / float(
            np.nanmax(np.r_[mean.ravel(), bins.ravel()])
        )
        mean, bins = mean * np.float32(volume_scale), bins * np.float32(volume_scale)
    left_mask = grid.axis_mm(0) < 0
    left = np.nansum(bins[:, left_mask], axis=(1, 2, 3)).astype(float)
    right = np.nansum(bins[:, ~left_mask], axis=(1, 2, 3)).astype(float)
    reconstructed = np.array([k not in empty for k in range(n_bins)])
    left[~reconstructed] = right[~reconstructed] = np.nan
    centres = (np.arange(n_bins) // nodal) * 360.0 / config.phase.bins
    results_path = write_results(
        out / RESULTS_NAME, campaign_dir=str(campaign_dir), config_toml=toml, grid=grid, mean=mean, bins=bins,
        bin_labels=labels, phase_centres_deg=centres, nodal_bins=nodal, reconstructed=reconstructed,
        cameras=used, averages=averages, skipped=[s.to_dict() for s in skipped], image_scale=image_scale,
        volume_scale=volume_scale, left=left, right=right, computed=computed, reused=reused,
        extend=None if self_calibration is None else partial(write_to_results, self_calibration=self_calibration),
    )  # fmt: skip
    figs = []
    if config.output.figures:
        ref = averages[len(averages) // 2]
        figs = _figures(out, grid, mean, bins, labels, reconstructed, centres, left, right, ref)
    log.info("processed %d views over %.0f deg: %s", len(averages), arc, results_path)
    return ProcessResult(results_path, figs, [a.angle_deg for a in averages], skipped, arc,
                         np.stack([a.counts for a in averages]), computed, reused)  # fmt: skip


def _figures(
    out, grid, mean, bins, labels, reconstructed, centres, left, right, ref: ViewAverage
) -> list[Path]:
    shown = np.flatnonzero(reconstructed)
    return [
        figures.pressure_and_spin_ratio(out / "pressure_sr.png", ref.pressure_snippet_pa, ref.sample_rate_hz,
                                        ref.sensor_names, ref.mode_time_s, ref.spin_ratio_series,
                                        f"view {ref.angle_deg:+.0f} deg: SR = {ref.mode['spin_ratio']:.2f}"),
        figures.phase_slices_xy(out / "phase_slices_xy.png", grid, bins[shown], [labels[k] for k in shown]),
        figures.phase_overhead(out / "phase_overhead.png", grid, bins[shown], [labels[k] for k in shown]),
        figures.symmetry(out / "symmetry.png", centres[shown], left[shown], right[shown]),
        figures.mean_slices(out / "mean_slices.png", grid, mean),
    ]  # fmt: skip
