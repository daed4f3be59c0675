"""One view's share of the pipeline (a Dask task): frame phases, streaming bin means, mode analysis.

:func:`average_view` reads a forced run once for the pressures and exposure pulses and once, in
chunks, for the frames (:func:`~reconstruction.averaging.stream_bin_means`: mean, per-bin means and
the input checksum in one pass). The result is cached in the output folder, keyed by the run file's
identity and the ``phase`` and ``averaging`` config, so a resumed run does not read the frames again.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ctc.runfile import open_run
from reconstruction.averaging import stream_bin_means
from reconstruction.pipeline import cache
from reconstruction.pipeline.config import ProcessConfig, config_from_toml
from reconstruction.pipeline.view_phase import run_phases

log = logging.getLogger(__name__)

SNIPPET_CYCLES = 8
"""Cycles of pressure kept per view for the pressure-trace figure."""


@dataclass
class ViewAverage:
    """Averages and phase statistics of one view."""

    angle_deg: float
    mean: np.ndarray
    """(rows, cols) mean of the frames with a defined phase."""
    bin_means: np.ndarray
    """(n_bins, rows, cols), NaN for an empty bin."""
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
    reused: bool = False

    ARRAYS = ("mean", "bin_means", "counts", "phase_deg", "bin_index", "mode_time_s", "spin_ratio_series",
              "nodal_angle_series_deg", "pressure_snippet_pa")  # fmt: skip
    SCALARS = ("angle_deg", "n_frames", "n_ill_defined", "checksum", "freq_hz", "delay_deg", "sample_rate_hz")


def view_cache_path(cache_dir: Path, angle_deg: float, forced_path: Path, config: ProcessConfig) -> Path:
    key = cache.make_key(cache.file_identity(forced_path), config.digest("phase", "averaging"))
    return cache_dir / f"view_{angle_deg:+06.1f}-{key}.h5"


def average_view(angle_deg: float, forced_path: str, config_toml: str, cache_dir: str | None) -> ViewAverage:
    """Phases, bin means, checksum and mode analysis of one view's forced run (cached)."""
    config = config_from_toml(config_toml)
    path = Path(forced_path)
    target = view_cache_path(Path(cache_dir), angle_deg, path, config) if cache_dir else None
    hit = cache.cached(target)
    if hit is not None:
        with hit:
            log.info("view %+.1f deg: averages reused from %s", angle_deg, target)
            return _load(hit)
    source = str(path)
    with open_run(path) as f:
        vp = run_phases(f, config.phase, source)
        means = stream_bin_means(f["camera/frames"], vp.bin_index, vp.n_bins, config.averaging.chunk_frames)
        snippet = f["daq/pressure_pa"][: int(SNIPPET_CYCLES * f["daq"].attrs["sample_rate_hz"] / vp.freq_hz)]
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["daq"].attrs["sensor_names"]]
        rate = float(f["daq"].attrs["sample_rate_hz"])
    result = ViewAverage(
        angle_deg=float(angle_deg),
        mean=means.mean,
        bin_means=means.bin_means,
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
    )
    log.info("view %+.1f deg: %d frames, %d ill-defined, counts %s", angle_deg, result.n_frames,
             result.n_ill_defined, result.counts.tolist())  # fmt: skip
    if target is not None:
        with cache.writing(target) as out:
            for name in ViewAverage.ARRAYS:
                out.create_dataset(name, data=getattr(result, name))
            for name in ViewAverage.SCALARS:
                out.attrs[name] = getattr(result, name)
            out.attrs["mode_json"] = json.dumps(result.mode)
            out.attrs["sensor_names_json"] = json.dumps(result.sensor_names)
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
                       sensor_names=json.loads(f.attrs["sensor_names_json"]), reused=True)  # fmt: skip
