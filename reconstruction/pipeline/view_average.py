"""One view's share of the pipeline (a Dask task): frame phases, corrected streaming bin means, mode analysis.

:func:`average_view` builds the view's correction chain (``[preprocess]``, from the view's ``dark.h5``,
``background.h5`` and ``flat.h5``: :func:`~reconstruction.preprocess.view_inputs`), reads the forced
run once for the pressures and exposure pulses and once, in chunks, for the frames
(:func:`~reconstruction.preprocess.corrected_bin_images`: the chain's per-frame steps fused into the
streaming mean, per-bin means and the raw frames' checksum in one pass), then finishes the means
with the chain's image stage (flat, background, bad pixels, clip, crop). The result carries the
view's mask and crop, so the reconstruction gets matching cameras and masks. It is cached in the
output folder, keyed by the run file's identity, the ``phase`` and ``averaging`` config and the chain
(its decided config and the checksums of its input runs), so a resumed run does not read the frames
again and a changed step or calibration run recomputes.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from foundation.run_reader import RunReader
from reconstruction.pipeline import cache
from reconstruction.pipeline.config import ProcessConfig, config_from_toml
from reconstruction.pipeline.view_phase import run_phases
from reconstruction.preprocess import CorrectionChain, CroppedCamera, corrected_bin_images, view_inputs

log = logging.getLogger(__name__)

SNIPPET_CYCLES = 8
"""Cycles of pressure kept per view for the pressure-trace figure."""


@dataclass
class ViewAverage:
    """Averages and phase statistics of one view."""

    angle_deg: float
    mean: np.ndarray
    """(rows', cols') corrected (and cropped) mean of the frames with a defined phase."""
    bin_means: np.ndarray
    """(n_bins, rows', cols') corrected, NaN for an empty bin."""
    mask: np.ndarray
    """(rows', cols') bool: True where the reconstruction uses a pixel (the view's masks, cropped)."""
    raw_shape: np.ndarray
    """(rows, cols) of the recorded frames (the calibration images' shape)."""
    crop_offset_px: np.ndarray
    """(row, col) of the corrected images' first pixel in the recorded frames."""
    counts: np.ndarray
    n_frames: int
    n_ill_defined: int
    checksum: str
    freq_hz: float
    delay_deg: float
    phase_deg: np.ndarray
    bin_index: np.ndarray
    mode: dict
    """Record values of the mode analysis (``ModeAnalysis.to_dict``)."""
    mode_time_s: np.ndarray
    spin_ratio_series: np.ndarray
    nodal_angle_series_deg: np.ndarray
    pressure_snippet_pa: np.ndarray
    """(samples, sensors): the first ``SNIPPET_CYCLES`` cycles, for the figure."""
    sample_rate_hz: float
    sensor_names: list[str] = field(default_factory=list)
    preprocess: dict = field(default_factory=dict)
    """``CorrectionChain.to_dict()`` of the chain that made the images."""
    reused: bool = False

    ARRAYS = ("mean", "bin_means", "mask", "raw_shape", "crop_offset_px", "counts", "phase_deg", "bin_index",
              "mode_time_s", "spin_ratio_series", "nodal_angle_series_deg", "pressure_snippet_pa")  # fmt: skip
    SCALARS = ("angle_deg", "n_frames", "n_ill_defined", "checksum", "freq_hz", "delay_deg", "sample_rate_hz")

    @property
    def image_key(self) -> str:
        """What the corrected images and mask depend on: the raw checksum, the chain and the mask."""
        mask_digest = hashlib.blake2b(np.packbits(self.mask).tobytes(), digest_size=8).hexdigest()
        return cache.make_key(self.checksum, self.preprocess, list(self.mask.shape), mask_digest)

    def view_camera(self, camera: Any) -> Any:
        """``camera`` (calibrated on the recorded frames) matched to this view's cropped images."""
        if tuple(self.mean.shape) == tuple(self.raw_shape):
            return camera
        return CroppedCamera(camera, tuple(self.crop_offset_px), tuple(self.mean.shape))


def view_cache_path(
    cache_dir: Path, angle_deg: float, forced_path: Path, config: ProcessConfig, chain: CorrectionChain
) -> Path:
    mask_files = [cache.file_identity(Path(m.image_file)) for m in chain.config.masks
                  if m.image_file is not None and Path(m.image_file).exists()]  # fmt: skip
    key = cache.make_key(cache.file_identity(forced_path), config.digest("phase", "averaging"), chain.to_dict(),
                         mask_files)  # fmt: skip
    return cache_dir / f"view_{angle_deg:+06.1f}-{key}.h5"


def view_chain(angle_deg: float, forced_path: Path, config: ProcessConfig) -> CorrectionChain:
    """The view's correction chain from the runs next to its forced run (``[preprocess]``)."""
    campaign_root = forced_path.parent.parent  # CAMPAIGN/view_XXX/forced.h5 (foundation.layout)
    inputs = view_inputs(campaign_root, angle_deg, config.preprocess, config.averaging.chunk_frames)
    return CorrectionChain(config.preprocess, inputs, view_angle_deg=angle_deg)


def average_view(angle_deg: float, forced_path: str, config_toml: str, cache_dir: str | None) -> ViewAverage:
    """Phases, corrected bin means, mask, checksum and mode analysis of one view's forced run (cached)."""
    config = config_from_toml(config_toml)
    path = Path(forced_path)
    chain = view_chain(angle_deg, path, config)
    target = view_cache_path(Path(cache_dir), angle_deg, path, config, chain) if cache_dir else None
    hit = cache.cached(target)
    if hit is not None:
        with hit:
            log.info("view %+.1f deg: averages reused from %s", angle_deg, target)
            return _load(hit)
    source = str(path)
    with RunReader(path) as run:
        vp = run_phases(run, config.phase, source)
        frames = run.frames()
        raw_shape = np.asarray(frames.image_shape, dtype=np.int64)
        bins, means = corrected_bin_images(
            frames.data, chain, vp.bin_index, vp.n_bins, config.averaging.chunk_frames
        )
    names, rate = list(vp.pressure.sensor_names), vp.pressure.sample_rate_hz
    snippet = vp.pressure.pressure_pa[: int(SNIPPET_CYCLES * rate / vp.freq_hz)]
    result = ViewAverage(
        angle_deg=float(angle_deg),
        mean=chain.image_stage(means.mean).images,
        bin_means=bins.images,
        mask=np.asarray(bins.mask, dtype=bool),
        raw_shape=raw_shape,
        crop_offset_px=np.asarray(chain.crop_offset_px, dtype=np.int64),
        counts=means.counts,
        n_frames=means.frames_read,
        n_ill_defined=int((vp.bin_index < 0).sum()),
        checksum=means.checksum,
        freq_hz=vp.freq_hz,
        delay_deg=vp.delay_deg,
        phase_deg=vp.phases.phase_deg,
        bin_index=vp.bin_index,
        mode=vp.mode.to_dict(),
        mode_time_s=vp.mode.time_s + vp.pressure_t0_s,
        spin_ratio_series=vp.mode.spin_ratio_series,
        nodal_angle_series_deg=vp.mode.nodal_angle_series_deg,
        pressure_snippet_pa=np.asarray(snippet, dtype=np.float32),
        sample_rate_hz=rate,
        sensor_names=names,
        preprocess=bins.chain,
    )
    log.info("view %+.1f deg: %d frames, %d ill-defined, counts %s, preprocess %s + %s", angle_deg,
             result.n_frames, result.n_ill_defined, result.counts.tolist(), chain.frame_steps,
             chain.image_steps)  # fmt: skip
    if target is not None:
        with cache.writing(target) as out:
            for name in ViewAverage.ARRAYS:
                out.create_dataset(name, data=getattr(result, name))
            for name in ViewAverage.SCALARS:
                out.attrs[name] = getattr(result, name)
            out.attrs["mode_json"] = json.dumps(result.mode)
            out.attrs["sensor_names_json"] = json.dumps(result.sensor_names)
            out.attrs.update(chain.attrs())
    return result


def _load(f) -> ViewAverage:
    arrays = {name: f[name][...] for name in ViewAverage.ARRAYS}
    scalars = {name: f.attrs[name] for name in ViewAverage.SCALARS}
    scalars["checksum"] = str(scalars["checksum"])
    for name in ("n_frames", "n_ill_defined"):
        scalars[name] = int(scalars[name])
    for name in ("angle_deg", "freq_hz", "delay_deg", "sample_rate_hz"):
        scalars[name] = float(scalars[name])
    return ViewAverage(**arrays, **scalars, mode=json.loads(f.attrs["mode_json"]),
                       sensor_names=json.loads(f.attrs["sensor_names_json"]),
                       preprocess=json.loads(f.attrs["preprocess"]), reused=True)  # fmt: skip
