"""One reconstruction of the pipeline (a Dask task): the mean volume or one bin's volume, cached.

The task gets the views' images (already scaled by the condition's one factor) and the cameras as
plain dicts (``camera.to_dict()``), reconstructs with the configured method and smooths. Its cache key
is the images' input checksums, the cameras, the scale factor and the ``grid`` and ``reconstruction``
config, so a resumed run reuses every finished volume.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from reconstruction.cameras.io import camera_from_dict
from reconstruction.grid import Grid
from reconstruction.pipeline import cache
from reconstruction.pipeline.config import ProcessConfig, config_from_toml
from reconstruction.postprocess import smooth
from reconstruction.reconstruct import reconstruct

log = logging.getLogger(__name__)


def grid_of(config: ProcessConfig, voxels_per_mm: float | None = None) -> Grid:
    """The ``[grid]`` box at its resolution, or at ``voxels_per_mm`` (e.g. the self-calibration's)."""
    g = config.grid
    return Grid(tuple(g.x_mm), tuple(g.y_mm), tuple(g.z_mm), voxels_per_mm=voxels_per_mm or g.voxels_per_mm)


def volume_key(
    label: str, image_keys: list[str], cameras: list[dict], scale: float, config: ProcessConfig
) -> str:
    """The cache key of one volume; ``image_keys``: each view's ``ViewAverage.image_key`` (its raw frames'
    checksum, the correction chain and the mask)."""
    return cache.make_key(
        label, list(image_keys), cameras, repr(scale), config.digest("grid", "reconstruction")
    )


def reconstruct_piece(
    label: str,
    images: list[np.ndarray],
    cameras: list[dict],
    config_toml: str,
    cache_path: str | None,
    masks: list[np.ndarray] | None = None,
) -> tuple[np.ndarray, bool]:
    """The smoothed volume (float32) of one piece, and whether it came from the cache.

    ``masks``: one bool image per view, True where a pixel is used (None, or all True: every pixel).
    """
    target = Path(cache_path) if cache_path else None
    hit = cache.cached(target)
    if hit is not None:
        with hit:
            log.info("volume %s reused from %s", label, target)
            return hit["volume"][...], True
    config = config_from_toml(config_toml)
    r = config.reconstruction
    volume = reconstruct(
        [np.asarray(im, dtype=np.float32) for im in images],
        [camera_from_dict(c, f"camera of {label}") for c in cameras],
        grid_of(config),
        method=r.method,
        iterations=r.iterations,
        relaxation=r.relaxation,
        skip_below=r.skip_below,
        mask=None if masks is None or all(np.all(m) for m in masks) else [np.asarray(m, bool) for m in masks],
        progress=False,
    )
    volume = smooth(volume, r.smooth_sigma_voxels)
    if target is not None:
        with cache.writing(target) as out:
            out.create_dataset("volume", data=volume)
            out.attrs["label"] = label
    return volume, False
