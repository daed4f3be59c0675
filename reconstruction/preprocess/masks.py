"""Per-view masks: the pixels the reconstruction may use, from polygons or mask images.

Regions (:class:`~reconstruction.preprocess.config.MaskRegion`) are given in full-sensor pixels and
mark what to leave out (the burner, walls, the painted part of the enclosure); the mask returned is
``True`` where a pixel is used, the convention of ``reconstruct(mask=...)``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from matplotlib.path import Path as PolygonPath

from reconstruction.errors import ReconstructionInputError
from reconstruction.preprocess.config import MaskRegion


def region_pixels(region: MaskRegion, shape: tuple[int, int]) -> np.ndarray:
    """(rows, cols) True inside ``region`` (pixel centres inside the polygon, or non-zero in the file)."""
    rows, cols = shape
    if region.polygon_px is not None:
        v, u = np.mgrid[0:rows, 0:cols]
        centres = np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)
        return PolygonPath(np.asarray(region.polygon_px)).contains_points(centres).reshape(shape)
    path = Path(str(region.image_file))
    if not path.exists():
        raise ReconstructionInputError(f"mask {region.name!r}: image_file {path} does not exist")
    if path.suffix == ".npy":
        image = np.load(path, allow_pickle=False)
    else:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise ReconstructionInputError(f"mask {region.name!r}: cannot read image_file {path}")
        if image.ndim == 3:
            image = image.max(axis=2)
    if image.shape != shape:
        raise ReconstructionInputError(
            f"mask {region.name!r}: image_file {path} is {image.shape}, the full sensor image is {shape}"
        )
    return image != 0


def view_mask(
    regions: list[MaskRegion], shape: tuple[int, int], view_angle_deg: float | None = None
) -> np.ndarray:
    """(rows, cols) True where a pixel is used: outside every region of this view (or of all views)."""
    used = np.ones(shape, dtype=bool)
    for region in regions:
        applies = region.view_angle_deg is None or (
            view_angle_deg is not None and abs(region.view_angle_deg - view_angle_deg) < 1e-6
        )
        if applies:
            used &= ~region_pixels(region, shape)
    return used
