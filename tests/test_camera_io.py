"""Cameras round-trip through JSON and HDF5, for every model."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from _calib_setup import PHANTOM_VOLUME_POINTS, phantom_camera

from reconstruction.cameras.errors import CameraFileError
from reconstruction.cameras.io import (
    camera_from_dict,
    load_camera_json,
    read_camera_h5,
    save_camera_json,
    write_camera_h5,
)
from reconstruction.cameras.polynomial import PolynomialCamera
from reconstruction.cameras.two_plane import TwoPlaneCamera


def polynomial_camera() -> PolynomialCamera:
    truth = phantom_camera(30.0)
    g = np.linspace(-12, 12, 9)
    world = np.stack(np.meshgrid(g, g, [0.0, -2.0], indexing="ij"), axis=-1).reshape(-1, 3)
    return PolynomialCamera.fit(world, truth.project(world), truth.image_shape)


def two_plane_camera() -> TwoPlaneCamera:
    truth = phantom_camera(-45.0)
    g = np.linspace(-12, 12, 9)
    world = np.stack(np.meshgrid(g, g, [0.0, -2.0], indexing="ij"), axis=-1).reshape(-1, 3)
    return TwoPlaneCamera.fit(world, truth.project(world), truth.image_shape)


@pytest.fixture(params=["pinhole", "polynomial", "two_plane"])
def camera(request):
    return {
        "pinhole": lambda: phantom_camera(-20.0),
        "polynomial": polynomial_camera,
        "two_plane": two_plane_camera,
    }[request.param]()


def assert_same(a, b) -> None:
    assert type(a) is type(b) and a.image_shape == b.image_shape
    assert np.array_equal(a.project(PHANTOM_VOLUME_POINTS), b.project(PHANTOM_VOLUME_POINTS))
    ra, rb = a.as_rational(), b.as_rational()
    assert all(np.array_equal(getattr(ra, k), getattr(rb, k)) for k in ("cu", "cv", "cw"))


def test_json_round_trip(camera, tmp_path) -> None:
    path = save_camera_json(camera, tmp_path / "cam.json")
    assert json.loads(path.read_text())["model"] == camera.to_dict()["model"]
    assert_same(camera, load_camera_json(path))


def test_hdf5_round_trip_with_units(camera, tmp_path) -> None:
    with h5py.File(tmp_path / "cams.h5", "w") as f:
        write_camera_h5(f.create_group("views/theta_+030"), camera)
    with h5py.File(tmp_path / "cams.h5", "r") as f:
        group = f["views/theta_+030"]
        assert group.attrs["model"] == camera.to_dict()["model"]
        assert all("units" in d.attrs for d in group.values() if isinstance(d, h5py.Dataset))
        assert group["image_shape"].attrs["units"] == "px (rows, cols)"
        loaded = read_camera_h5(group)
    assert_same(camera, loaded)


def test_fit_summary_survives_serialisation(tmp_path) -> None:
    cam = polynomial_camera()
    loaded = load_camera_json(save_camera_json(cam, tmp_path / "p.json"))
    assert loaded.fit_summary["n_points"] == cam.fit_report.n_points
    assert loaded.fit_summary["rms_px"] == pytest.approx(cam.fit_report.rms_px)


def test_bad_camera_data_gives_clear_errors(tmp_path) -> None:
    with pytest.raises(CameraFileError, match="model = 'fisheye' is not a known camera model"):
        camera_from_dict({"model": "fisheye"})
    with pytest.raises(CameraFileError, match="invalid pinhole camera"):
        camera_from_dict({"model": "pinhole", "matrix": [[1, 2], [3, 4]], "image_shape": [4, 4]})
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(CameraFileError, match="bad.json: not valid JSON"):
        load_camera_json(tmp_path / "bad.json")
    with pytest.raises(CameraFileError, match="cannot read camera file"):
        load_camera_json(tmp_path / "missing.json")
    with h5py.File(tmp_path / "x.h5", "w") as f:
        with pytest.raises(CameraFileError, match="not a camera group"):
            read_camera_h5(f.create_group("other"))
