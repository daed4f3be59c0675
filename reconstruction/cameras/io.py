"""Save and load any camera model as JSON or as an HDF5 group, dispatching on ``to_dict()["model"]``.

A camera's ``to_dict()`` is the single description of its parameters; JSON stores it verbatim, HDF5
maps it onto a group: numeric arrays become datasets with a ``units`` attribute, scalars and strings
become attributes, nested dicts (the fit summary) subgroups. Nothing is pickled or evaluated: loading
builds the camera through its model's ``from_dict``.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from reconstruction.cameras.base import Camera
from reconstruction.cameras.errors import CameraFileError
from reconstruction.cameras.pinhole import PinholeCamera
from reconstruction.cameras.polynomial import PolynomialCamera
from reconstruction.cameras.rational import RationalCamera
from reconstruction.cameras.two_plane import TwoPlaneCamera

FORMAT = "annular-ctc camera"
FORMAT_VERSION = "1"

# models whose modules import this one: loaded on first use
_LAZY_MODELS = {
    "corrected": ("reconstruction.self_calibration.correction", "CorrectedCamera"),
    "cropped": ("reconstruction.preprocess.cropped_camera", "CroppedCamera"),
    "framed": ("reconstruction.calib_diagnostics.framed", "FramedCamera"),
}


def _lazy_from_dict(model: str) -> Callable[[dict], Camera]:
    module, name = _LAZY_MODELS[model]

    def from_dict(data: dict) -> Camera:
        return getattr(importlib.import_module(module), name).from_dict(data)

    return from_dict


CAMERA_MODELS: dict[str, Callable[[dict], Camera]] = {
    **{model: _lazy_from_dict(model) for model in _LAZY_MODELS},
    "pinhole": PinholeCamera.from_dict,
    "polynomial": PolynomialCamera.from_dict,
    "rational": RationalCamera.from_dict,
    "two_plane": TwoPlaneCamera.from_dict,
}

UNITS = {
    "matrix": "px per mm, homogeneous: [u w, v w, w] = P [x_mm, y_mm, z_mm, 1]",
    "image_shape": "px (rows, cols)",
    "coeffs": "normalised px per normalised monomial (u, v columns; see terms)",
    "terms": "exponents (a, b, c) of x^a y^b z^c",
    "denominator_coeffs": "1 per normalised monomial (the denominator's constant term is 1)",
    "denominator_terms": "exponents (a, b, c) of x^a y^b z^c",
    "guess_matrix": "px per mm (affine world -> image start for the inversion)",
}


def _units(key: str) -> str:
    if key in UNITS:
        return UNITS[key]
    for suffix, unit in (("_mm", "mm"), ("_px", "px"), ("_deg", "deg")):
        if key.endswith(suffix):
            return unit
    return "1"


def camera_from_dict(data: dict, source: str = "camera data") -> Camera:
    """Build a camera from its ``to_dict()`` form; :class:`CameraFileError` on unknown or bad data."""
    if not isinstance(data, dict):
        raise CameraFileError(f"{source}: a camera must be a mapping with a 'model' field")
    model = data.get("model")
    if model not in CAMERA_MODELS:
        raise CameraFileError(
            f"{source}: model = {model!r} is not a known camera model {sorted(CAMERA_MODELS)}"
        )
    try:
        return CAMERA_MODELS[model](data)
    except (KeyError, TypeError, ValueError) as exc:
        raise CameraFileError(f"{source}: invalid {model} camera: {exc}") from None


def camera_to_json(camera: Camera) -> str:
    """The camera as JSON text (its ``to_dict()``)."""
    return json.dumps(camera.to_dict(), indent=1)


def camera_from_json(text: str, source: str = "JSON text") -> Camera:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CameraFileError(f"{source}: not valid JSON: {exc}") from None
    return camera_from_dict(data, source)


def save_camera_json(camera: Camera, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(camera_to_json(camera) + "\n")
    return path


def load_camera_json(path: str | Path) -> Camera:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise CameraFileError(f"{path}: cannot read camera file: {exc.strerror}") from None
    return camera_from_json(text, str(path))


def _write_mapping(group: h5py.Group, data: dict) -> None:
    for key, value in data.items():
        if value is None:
            continue
        if isinstance(value, dict):
            _write_mapping(group.create_group(key), value)
        elif isinstance(value, str | bool | int | float):
            group.attrs[key] = value
        else:
            dataset = group.create_dataset(key, data=np.asarray(value))
            dataset.attrs["units"] = _units(key)


def _plain(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _read_mapping(group: h5py.Group) -> dict:
    data: dict[str, Any] = {
        k: _plain(v) for k, v in group.attrs.items() if k not in ("format", "format_version")
    }
    for key, item in group.items():
        data[key] = _read_mapping(item) if isinstance(item, h5py.Group) else item[()].tolist()
    return data


def write_camera_h5(group: h5py.Group, camera: Camera) -> h5py.Group:
    """Store ``camera`` in an (empty) HDF5 group: datasets with units, scalar attributes."""
    group.attrs["format"] = FORMAT
    group.attrs["format_version"] = FORMAT_VERSION
    _write_mapping(group, camera.to_dict())
    return group


def read_camera_h5(group: h5py.Group) -> Camera:
    """The camera stored by :func:`write_camera_h5` in ``group``."""
    if group.attrs.get("format") != FORMAT:
        raise CameraFileError(
            f"{group.file.filename}:{group.name}: not a camera group (format attribute missing)"
        )
    return camera_from_dict(_read_mapping(group), f"{group.file.filename}:{group.name}")
