"""Calibration images for the diagnostics: PNG / TIFF (OpenCV), ``.npy`` arrays or calibration run files."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from reconstruction.calibration.runs import mean_calibration_image
from reconstruction.cameras.errors import CalibrationError

IMAGE_SUFFIXES = (".png", ".tif", ".tiff")
RUN_SUFFIXES = (".h5", ".hdf5")


@dataclass(frozen=True)
class InputImage:
    image: np.ndarray  # float64 (rows, cols)
    name: str
    view_angle_deg: float | None


def load_image(path: str | Path) -> InputImage:
    """One calibration image: a grey image file, a 2D ``.npy`` array, or a run file's mean frame."""
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.exists():
        raise CalibrationError(f"input {path}: no such file")
    if suffix in RUN_SUFFIXES:
        mean = mean_calibration_image(path)
        return InputImage(mean.image, path.stem, mean.view_angle_deg)
    if suffix == ".npy":
        image = _load_npy(path)
    elif suffix in IMAGE_SUFFIXES:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise CalibrationError(f"input {path}: OpenCV cannot read it as an image")
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    else:
        raise CalibrationError(
            f"input {path}: suffix {suffix!r} is not one of {IMAGE_SUFFIXES + ('.npy',) + RUN_SUFFIXES}"
        )
    if image.ndim != 2:
        raise CalibrationError(
            f"input {path}: a calibration image must be 2D (rows, cols), got {image.shape}"
        )
    return InputImage(np.asarray(image, dtype=np.float64), path.stem, None)


def _load_npy(path: Path) -> np.ndarray:
    """A numeric ``.npy`` array; text, truncated and pickled (object) files are refused, never unpickled."""
    with path.open("rb") as f:
        if f.read(6) != b"\x93NUMPY":  # the format's magic string (NumPy NEP 1, "Format specification")
            raise CalibrationError(
                f"input {path}: not a NumPy .npy file (no .npy header: text or another format)"
            )
    try:
        return np.load(path, allow_pickle=False)
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise CalibrationError(
                f"input {path}: holds Python objects (pickled), which are never loaded: "
                "save a numeric 2D array"
            ) from None
        raise CalibrationError(f"input {path}: a damaged .npy file ({exc})") from None
    except (OSError, EOFError) as exc:
        raise CalibrationError(f"input {path}: a damaged .npy file ({exc})") from None


def load_images(paths: Sequence[str | Path]) -> list[InputImage]:
    """Several images of one camera: all of the same size (else a clear error)."""
    if not paths:
        raise CalibrationError("no input images given")
    images = [load_image(p) for p in paths]
    shapes = sorted({im.image.shape for im in images})
    if len(shapes) > 1:
        by_shape = {s: [im.name for im in images if im.image.shape == s][:3] for s in shapes}
        raise CalibrationError(f"input images of mixed sizes (rows, cols): {by_shape}")
    return images
