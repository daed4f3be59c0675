"""The pipeline's one results file (HDF5): volumes, grid, cameras, views, counts, modes, provenance.

::

    /                    attrs: format, format_version, package_version, created_utc, campaign_dir,
                         config_toml, views_used_deg, arc_deg, image_scale_factor, volume_scale_factor
    /grid                attrs x_mm, y_mm, z_mm, voxels_per_mm, shape; datasets x_mm, y_mm, z_mm (centres)
    /volumes/mean        (nx, ny, nz) float32
    /volumes/bins        (n_bins, nx, ny, nz) float32, NaN for a bin not reconstructed;
                         attrs phase_centres_deg, nodal_bins, labels, reconstructed
    /cameras/view_+00.0  each used view's camera (reconstruction.cameras.io), attrs rms_px, max_px, n_points;
                         residuals_px: each dot's fit residual
    /views               angle_deg, counts (views, bins), n_frames, n_ill_defined, freq_hz, delay_deg,
                         checksum; attrs skipped_json; /views/phases/view_*: phase_deg, bin_index per frame;
                         /views/preprocess/view_*: attr preprocess (the correction chain, JSON), mask (bool)
    /modes               per view: a_plus_pa, a_minus_pa, spin_ratio, amplitude_pa, nodal_drift_rad_s;
                         /modes/series/view_*: time_s, spin_ratio, nodal_angle_deg
    /symmetry            left, right: heat release (sum over X < 0 and X > 0) of each bin volume
    /provenance          attrs package_version, config_toml, input_checksums_json, computed_json, reused_json
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from foundation.layout import view_dir_name
from foundation.runfile import utc_now
from foundation.version import __version__
from reconstruction.cameras.io import write_camera_h5
from reconstruction.grid import Grid

FORMAT = "annular-ctc campaign results"
FORMAT_VERSION = "1.0"


def _dataset(group: h5py.Group, name: str, data: Any, units: str) -> None:
    d = group.create_dataset(name, data=data)
    d.attrs["units"] = units


def write_results(path: Path, *, campaign_dir: str, config_toml: str, grid: Grid, mean: np.ndarray,
                  bins: np.ndarray, bin_labels: list[str], phase_centres_deg: np.ndarray, nodal_bins: int,
                  reconstructed: np.ndarray, cameras: list, averages: list, skipped: list[dict],
                  image_scale: float, volume_scale: float, left: np.ndarray, right: np.ndarray,
                  computed: list[str], reused: list[str],
                  extend: Callable[[h5py.File], None] | None = None) -> Path:  # fmt: skip
    """Write the results file (replacing an earlier one atomically).

    ``extend(f)``, if given, adds further groups to the open file before it replaces the earlier one, so
    the results file is always whole.
    """
    angles = [a.angle_deg for a in averages]
    tmp = path.with_name(path.name + ".partial")
    with h5py.File(tmp, "w") as f:
        root = f.attrs
        root["format"], root["format_version"] = FORMAT, FORMAT_VERSION
        root["package_version"], root["created_utc"] = __version__, utc_now()
        root["campaign_dir"], root["config_toml"] = campaign_dir, config_toml
        root["views_used_deg"] = np.asarray(angles, dtype=float)
        root["arc_deg"] = float(max(angles) - min(angles))
        root["image_scale_factor"], root["volume_scale_factor"] = image_scale, volume_scale
        g = f.create_group("grid")
        g.attrs.update({"x_mm": grid.x_mm, "y_mm": grid.y_mm, "z_mm": grid.z_mm,
                        "voxels_per_mm": grid.voxels_per_mm, "shape": grid.shape})  # fmt: skip
        for k, name in enumerate(("x_mm", "y_mm", "z_mm")):
            _dataset(g, name, grid.axis_mm(k), "mm")
        v = f.create_group("volumes")
        _dataset(v, "mean", mean, "a.u.")
        _dataset(v, "bins", bins, "a.u.")
        v["bins"].attrs.update({"phase_centres_deg": phase_centres_deg, "nodal_bins": nodal_bins,
                                "labels": bin_labels, "reconstructed": reconstructed})  # fmt: skip
        cams = f.create_group("cameras")
        for cam in cameras:
            group = write_camera_h5(cams.create_group(view_dir_name(cam.angle_deg)), cam.camera)
            group.attrs.update({"rms_px": cam.rms_px, "max_px": cam.max_px, "n_points": cam.n_points,
                                "view_angle_deg": cam.angle_deg})  # fmt: skip
            _dataset(group, "residuals_px", cam.residuals_px, "px")
        views = f.create_group("views")
        _dataset(views, "angle_deg", np.asarray(angles), "deg")
        _dataset(views, "counts", np.stack([a.counts for a in averages]), "frames")
        _dataset(views, "n_frames", [a.n_frames for a in averages], "frames")
        _dataset(views, "n_ill_defined", [a.n_ill_defined for a in averages], "frames")
        _dataset(views, "freq_hz", [a.freq_hz for a in averages], "Hz")
        _dataset(views, "delay_deg", [a.delay_deg for a in averages], "deg")
        views.create_dataset("checksum", data=[a.checksum for a in averages], dtype=h5py.string_dtype())
        views.attrs["skipped_json"] = json.dumps(skipped)
        for a in averages:
            p = views.create_group(f"phases/{view_dir_name(a.angle_deg)}")
            _dataset(p, "phase_deg", a.phase_deg, "deg")
            _dataset(p, "bin_index", a.bin_index, "1")
            _dataset(
                views,
                f"{view_dir_name(a.angle_deg)}/mean_image",
                np.asarray(a.mean, np.float32),
                "counts (before the condition's image scale factor)",
            )
            chain = views.create_group(f"preprocess/{view_dir_name(a.angle_deg)}")
            chain.attrs["preprocess"] = json.dumps(a.preprocess, sort_keys=True)
            _dataset(chain, "mask", a.mask, "1 (True = pixel used)")
        modes = f.create_group("modes")
        for key, units in (("a_plus_pa", "Pa"), ("a_minus_pa", "Pa"), ("spin_ratio", "1"),
                           ("amplitude_pa", "Pa"), ("nodal_drift_rad_s", "rad/s")):  # fmt: skip
            _dataset(
                modes, key, [np.nan if a.mode.get(key) is None else a.mode[key] for a in averages], units
            )
        for a in averages:
            s = modes.create_group(f"series/{view_dir_name(a.angle_deg)}")
            _dataset(s, "time_s", a.mode_time_s, "s")
            _dataset(s, "spin_ratio", a.spin_ratio_series, "1")
            _dataset(s, "nodal_angle_deg", a.nodal_angle_series_deg, "deg")
        sym = f.create_group("symmetry")
        _dataset(sym, "left", left, "a.u.")
        _dataset(sym, "right", right, "a.u.")
        prov = f.create_group("provenance").attrs
        prov["package_version"], prov["config_toml"] = __version__, config_toml
        prov["input_checksums_json"] = json.dumps({view_dir_name(a.angle_deg): a.checksum for a in averages})
        prov["computed_json"], prov["reused_json"] = json.dumps(computed), json.dumps(reused)
        if extend is not None:
            extend(f)
    tmp.replace(path)
    return path
