"""Files of the self-calibration: its inputs and its result file.

Input: a processed campaign's ``results.h5`` (``ctc process``: mean images, cameras, grid; see
:func:`read_results`), or the stand-alone layout ``self_calibration_input.h5`` (tests, simulations, a
hand-made campaign)::

    /views/<k>/mean_image     float (rows, cols), the mean image of view k (counts)
    /views/<k>              attrs: camera = the camera's to_dict() as JSON text, view_angle_deg (optional)
    /                        attrs (optional): grid_x_mm, grid_y_mm, grid_z_mm (lo, hi), voxels_per_mm

Result (``self_calibration.h5``)::

    /views/<k>/camera                 the corrected camera (reconstruction.cameras.io HDF5 group)
    /views/<k>/disparity_before/...   the window table of the first round (centres_px, disparity_px,
    /views/<k>/disparity_after/...    covariance_px2, correlation, weight), px
    /                                 attrs: summary (JSON text of SelfCalibrationResult.summary())
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from reconstruction.cameras.base import Camera
from reconstruction.cameras.io import camera_from_json, read_camera_h5, write_camera_h5
from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid
from reconstruction.self_calibration.self_calibrate import SelfCalibrationResult

INPUT_NAME = "self_calibration_input.h5"
RESULT_NAME = "self_calibration.h5"
UNITS = {
    "centres_px": "px (u, v)",
    "disparity_px": "px (du, dv), recorded - reprojected",
    "covariance_px2": "px^2",
    "correlation": "1",
    "weight": "1 (robust weight, 0 = rejected)",
}


def write_input(
    path: str | Path, images, cameras: list[Camera], grid: Grid | None = None, view_angles_deg=None
) -> Path:
    """Write the input layout (for tests, simulations, or a hand-made campaign)."""
    path = Path(path)
    with h5py.File(path, "w") as f:
        for k, (image, cam) in enumerate(zip(images, cameras, strict=True)):
            g = f.create_group(f"views/{k}")
            ds = g.create_dataset("mean_image", data=np.asarray(image, dtype=np.float32))
            ds.attrs["units"] = "counts"
            g.attrs["camera"] = json.dumps(cam.to_dict())
            if view_angles_deg is not None:
                g.attrs["view_angle_deg"] = float(view_angles_deg[k])
        if grid is not None:
            f.attrs["grid_x_mm"], f.attrs["grid_y_mm"], f.attrs["grid_z_mm"] = grid.x_mm, grid.y_mm, grid.z_mm
            f.attrs["voxels_per_mm"] = grid.voxels_per_mm
    return path


@contextmanager
def _reading(path: Path, what: str) -> Iterator[h5py.File]:
    """``path`` open for reading; a file HDF5 cannot read (garbage, truncated) is refused by name."""
    try:
        with h5py.File(path, "r") as f:
            yield f
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise ReconstructionError(
            f"{path}: cannot read it as {what} (HDF5: {' '.join(str(exc).split())})"
        ) from None


def read_input(path: str | Path) -> tuple[list[np.ndarray], list[Camera], Grid | None]:
    """(mean images, cameras, grid or None) from the input layout."""
    path = Path(path)
    if not path.exists():
        raise ReconstructionError(f"{path}: no self-calibration input (expected /views/<k>/mean_image)")
    with _reading(path, "a self-calibration input") as f:
        if "views" not in f or not len(f["views"]):
            raise ReconstructionError(f"{path}: no /views/<k> groups")
        keys = sorted(f["views"], key=int)
        images, cameras = [], []
        for k in keys:
            g = f["views"][k]
            if "mean_image" not in g or "camera" not in g.attrs:
                raise ReconstructionError(
                    f"{path}:/views/{k} needs a mean_image dataset and a camera attribute"
                )
            images.append(g["mean_image"][()].astype(np.float64))
            cameras.append(camera_from_json(g.attrs["camera"], f"{path}:/views/{k}"))
        grid = None
        if "grid_x_mm" in f.attrs:
            grid = Grid(
                x_mm=tuple(f.attrs["grid_x_mm"]),
                y_mm=tuple(f.attrs["grid_y_mm"]),
                z_mm=tuple(f.attrs["grid_z_mm"]),
                voxels_per_mm=float(f.attrs["voxels_per_mm"]),
            )
    return images, cameras, grid


def write_result(path: str | Path, result: SelfCalibrationResult) -> Path:
    """Store the corrected cameras, the disparity maps and the summary."""
    path = Path(path)
    with h5py.File(path, "w") as f:
        write_result_into(f, result)
    return path


def write_result_into(f: h5py.Group, result: SelfCalibrationResult) -> None:
    """The result layout (attribute ``summary``, ``views/<k>/...``) inside an open file or group."""
    f.attrs["summary"] = json.dumps(result.summary())
    for k, cam in enumerate(result.cameras):
        g = f.create_group(f"views/{k}")
        write_camera_h5(g.create_group("camera"), cam)
        for name, dmap in (("disparity_before", result.before[k]), ("disparity_after", result.after[k])):
            d = g.create_group(name)
            for key, values in dmap.to_dict().items():
                d.create_dataset(key, data=np.asarray(values, dtype=np.float64)).attrs["units"] = UNITS[key]


def read_results(path: str | Path) -> tuple[list[np.ndarray], list[Camera], Grid, list[float]]:
    """(mean images, cameras, grid, view angles) of a processed campaign's ``results.h5`` (``ctc process``).

    The images are ``/views/<view>/mean_image`` times the file's ``image_scale_factor`` (the scaling the
    reconstructions used), the cameras ``/cameras/<view>`` (the self-corrected ones if the pipeline
    self-calibrated), the grid ``/grid``.
    """
    path = Path(path)
    if not path.exists():
        raise ReconstructionError(f"{path}: no results file")
    with _reading(path, "a campaign results file") as f:
        if "cameras" not in f or "grid" not in f:
            raise ReconstructionError(f"{path}: not a campaign results file (no /cameras or /grid)")
        names = sorted(f["cameras"], key=lambda name: float(f["cameras"][name].attrs["view_angle_deg"]))
        missing = [n for n in names if f"views/{n}/mean_image" not in f]
        if missing:
            raise ReconstructionError(
                f"{path}: no mean image for {', '.join(missing)} (/views/<view>/mean_image; "
                "files from before the pipeline stored them: process the campaign again)"
            )
        scale = float(f.attrs.get("image_scale_factor", 1.0))
        images = [f[f"views/{n}/mean_image"][()].astype(np.float64) * scale for n in names]
        cameras = [read_camera_h5(f["cameras"][n]) for n in names]
        angles = [float(f["cameras"][n].attrs["view_angle_deg"]) for n in names]
        g = f["grid"].attrs
        grid = Grid(
            x_mm=tuple(g["x_mm"]),
            y_mm=tuple(g["y_mm"]),
            z_mm=tuple(g["z_mm"]),
            voxels_per_mm=float(g["voxels_per_mm"]),
        )
    return images, cameras, grid, angles
