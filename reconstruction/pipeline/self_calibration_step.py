"""The pipeline's self-calibration step: correct the calibrated cameras from the views' mean images.

With ``[self_calibration] enabled = true`` the campaign's (scaled) mean images and calibrated cameras go
through :func:`reconstruction.self_calibration.self_calibrate` on the configured grid box at
``self_calibration.voxels_per_mm`` (coarser than the final grid), and the corrected cameras
(``CorrectedCamera``: base = the calibrated camera, record = the correction's history) replace the
calibrated ones for the mean and every phase volume, so the volume cache keys follow them. The result is
cached in ``OUT/cache/self_calibration-KEY.h5`` (key: the views' image keys (raw checksum, correction
chain, mask), their cameras, the image scale and the ``grid`` and ``self_calibration`` config) and copied
into the results file::

    /self_calibration            attrs summary (JSON), views_deg
    /self_calibration/views/<k>/camera, disparity_before/..., disparity_after/...   (k: index of the view)

The results file also holds every view's mean image (``/views/<view_dir>/mean_image``, counts before the
condition's scaling, written by :func:`~reconstruction.pipeline.results.write_results`), so that
``ctc self-calibrate --results OUT/results.h5`` can run on a processed campaign.
"""

from __future__ import annotations

import json
import logging
from dataclasses import replace
from pathlib import Path

import h5py

from reconstruction.cameras.io import read_camera_h5
from reconstruction.pipeline import cache
from reconstruction.pipeline.calibration_step import ViewCamera
from reconstruction.pipeline.config import ProcessConfig
from reconstruction.pipeline.view_average import ViewAverage
from reconstruction.pipeline.volumes import grid_of
from reconstruction.self_calibration import io
from reconstruction.self_calibration.self_calibrate import SelfCalibrationSettings, self_calibrate

log = logging.getLogger(__name__)

GROUP = "self_calibration"


def settings_of(config: ProcessConfig) -> SelfCalibrationSettings:
    sc = config.self_calibration
    return SelfCalibrationSettings(
        correction_order=sc.correction_order,
        max_rounds=sc.max_rounds,
        tolerance_px=sc.tolerance_px,
        tolerance_u_px=sc.tolerance_px,
        warp_tolerance_px=sc.warp_tolerance_px,
    )


def self_calibrate_views(
    used: list[ViewCamera],
    averages: list[ViewAverage],
    image_scale: float,
    config: ProcessConfig,
    cache_dir: Path,
) -> tuple[list[ViewCamera], Path | None]:
    """The views with self-calibrated cameras and the cached result file (unchanged and None when off)."""
    if not config.self_calibration.enabled:
        return used, None
    key = cache.make_key(
        "self_calibration",
        [a.image_key for a in averages],
        [u.camera.to_dict() for u in used],
        repr(image_scale),
        config.digest("grid", "self_calibration"),
    )
    target = Path(cache_dir) / f"self_calibration-{key}.h5"
    hit = cache.cached(target)
    if hit is None:
        result = self_calibrate(
            [a.mean * image_scale for a in averages],
            [u.camera for u in used],
            grid_of(config, config.self_calibration.voxels_per_mm),
            settings_of(config),
        )
        with cache.writing(target) as f:
            io.write_result_into(f, result)
            f.attrs["views_deg"] = [u.angle_deg for u in used]
        cameras = result.cameras
    else:
        with hit:
            log.info("self-calibration reused from %s", target)
            cameras = [read_camera_h5(hit[f"views/{k}/camera"]) for k in range(len(used))]
    return [replace(u, camera=cam) for u, cam in zip(used, cameras, strict=True)], target


def write_to_results(f: h5py.File, self_calibration: Path) -> None:
    """Copy the self-calibration (summary, views' cameras and disparity maps) into the open results file."""
    with h5py.File(self_calibration, "r") as src:
        group = f.create_group(GROUP)
        for name in ("summary", "views_deg"):
            group.attrs[name] = src.attrs[name]
        src.copy(src["views"], group, name="views")


def summary_of(results_path: Path) -> dict | None:
    """The self-calibration summary stored in a results file (None if it did not run)."""
    with h5py.File(results_path, "r") as f:
        return json.loads(f[GROUP].attrs["summary"]) if GROUP in f else None
